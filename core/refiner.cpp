#include "core/refiner.h"

#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <string>

#include "core/errors.h"
#include "core/hex_topology.h"
#include "core/patterns.h"
#include "core/units.h"

namespace hexrefine {

namespace {

constexpr int64_t F = kCellUnits;
using MAcc = openvdb::tree::ValueAccessor<const MaskTree>;
using IAcc = openvdb::tree::ValueAccessor<const Int32Tree>;

class PhaseClock {
public:
    explicit PhaseClock(RefineReport& r)
        : r_(r), t_(std::chrono::steady_clock::now()), cpu_(processCpuSeconds()) {}
    void lap(const std::string& name) {
        const auto now = std::chrono::steady_clock::now();
        const double cpu = processCpuSeconds();
        const double s = std::chrono::duration<double>(now - t_).count(), c = cpu - cpu_;
        t_ = now;
        cpu_ = cpu;
        for (auto& p : r_.phases)
            if (p.name == name) {
                p.seconds += s;
                p.cpuSeconds += c;
                return;
            }
        r_.phases.push_back({name, s, c});
    }

private:
    RefineReport& r_;
    std::chrono::steady_clock::time_point t_;
    double cpu_;
};

MaskTree::Ptr voxelizedCopy(const MaskTree& t) {
    auto c = std::make_shared<MaskTree>(t);
    if (c->hasActiveTiles()) c->voxelizeActiveTiles();
    return c;
}

// An index over a cell set: value = position of the cell in tree (leaf, offset) order.
struct CellIndex {
    Int32Tree::Ptr tree;
    std::vector<int64_t> leafStart;  // first position of each leaf
    int64_t size = 0;
};

CellIndex buildIndex(const MaskTree& cellsIn) {
    auto cells = voxelizedCopy(cellsIn);
    CellIndex ix;
    ix.tree = std::make_shared<Int32Tree>(*cells, -1, openvdb::TopologyCopy());
    openvdb::tree::LeafManager<Int32Tree> lm(*ix.tree);
    ix.leafStart.assign(lm.leafCount() + 1, 0);
    for (size_t i = 0; i < lm.leafCount(); ++i)
        ix.leafStart[i + 1] = ix.leafStart[i] + int64_t(lm.leaf(i).onVoxelCount());
    ix.size = ix.leafStart.back();
    if (ix.size > int64_t(INT32_MAX)) throw InputError("too many cells in one level for this build");
    tbb::parallel_for(tbb::blocked_range<size_t>(0, lm.leafCount()), [&](const auto& r) {
        for (size_t i = r.begin(); i != r.end(); ++i) {
            int32_t k = int32_t(ix.leafStart[i]);
            auto& leaf = lm.leaf(i);
            for (auto it = leaf.beginValueOn(); it; ++it) it.setValue(k++);
        }
    });
    return ix;
}

int sideOf(const Coord& c, int d) { return (c[d] & 1) ? -1 : 1; }
int sheetIndex(int d, int side) { return 2 * d + (side > 0 ? 1 : 0); }

bool isEightCubes(const Pattern& p) {
    if (p.hexes.size() != 8) return false;
    bool seen[8] = {false};
    for (const auto& hv : p.hexes) {
        Key lo = p.nodes[hv[0]];
        for (uint16_t n : hv)
            for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p.nodes[n][a]);
        if ((lo.x != 0 && lo.x != F / 2) || (lo.y != 0 && lo.y != F / 2) || (lo.z != 0 && lo.z != F / 2))
            return false;
        std::array<Key, 8> want, got;
        for (int i = 0; i < 8; ++i) {
            want[i] = {lo.x + kCorner[i][0] * F / 2, lo.y + kCorner[i][1] * F / 2, lo.z + kCorner[i][2] * F / 2};
            got[i] = p.nodes[hv[i]];
        }
        std::sort(want.begin(), want.end());
        std::sort(got.begin(), got.end());
        if (want != got) return false;
        const int o = int(lo.x / (F / 2)) + 2 * int(lo.y / (F / 2)) + 4 * int(lo.z / (F / 2));
        if (seen[o]) return false;
        seen[o] = true;
    }
    return true;
}

std::string coordStr(int L, const Coord& c);

// Off the hot loops: a ghost cell whose first node id no rank sent.
[[noreturn, gnu::cold, gnu::noinline]] void throwUnnumbered(int L, const Coord& cell, int node) {
    throw InternalError("assembly: node " + std::to_string(node) + " of " + coordStr(L, cell) +
                        " is owned by a cell no rank numbered for this one");
}

std::string coordStr(int L, const Coord& c) {
    return "level " + std::to_string(L) + " cell (" + std::to_string(c.x()) + "," + std::to_string(c.y()) +
           "," + std::to_string(c.z()) + ")";
}

// --- synthesis ---------------------------------------------------------------------

struct Synthesis {
    CellIndex index;
    std::vector<Coord> cells;
    std::vector<uint32_t> pattern;
};

Synthesis synthesizeLevel(int L, const LevelDomain& dom, const LevelMarks& marks, const MaskTree& split,
                          PatternTable& table, const RefineOptions& opt, LevelStats& stats,
                          const CoordBBox* ownedCells) {
    Synthesis syn;
    // Cells deep inside R_L see only uniform neighbours: they end as 8 cubes without
    // being looked at. Everything else that was touched is synthesized.
    auto interior = voxelizedCopy(split);
    openvdb::tools::erodeActiveValues(*interior, 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                      openvdb::tools::IGNORE_TILES);
    auto set = voxelizedCopy(*marks.region[3]);
    set->topologyDifference(*interior);
    syn.index = buildIndex(*set);
    syn.cells.resize(size_t(syn.index.size));
    {
        openvdb::tree::LeafManager<const Int32Tree> lm(*syn.index.tree);
        tbb::parallel_for(tbb::blocked_range<size_t>(0, lm.leafCount()), [&](const auto& r) {
            for (size_t i = r.begin(); i != r.end(); ++i)
                for (auto it = lm.leaf(i).cbeginValueOn(); it; ++it) syn.cells[size_t(*it)] = it.getCoord();
        });
    }
    const uint32_t cube = table.cube(L == 0);
    syn.pattern.assign(syn.cells.size(), cube);

    // On a rank, pass d is made only where it is read: the assembly reads the final
    // patterns 1 base cell around the owned cells, and a pass reads the previous one's
    // patterns 1 cell around (the propagation), so pass d out to 1 base cell + 2 - d
    // cells. The ghost beyond is there for the marks and regions those cells read.
    CoordBBox upTo[3];
    for (int d = 0; d < 3 && ownedCells; ++d) {
        upTo[d] = *ownedCells;
        if (!upTo[d].empty()) upTo[d].expand((1 << L) + 2 - d);
    }
    auto made = [&](int d, const Coord& c) { return !ownedCells || upTo[d].isInside(c); };
    tbb::combinable<int64_t> threes([] { return int64_t(0); }), gathered([] { return int64_t(0); });
    tbb::enumerable_thread_specific<LocalTransitions> transitions([&] { return LocalTransitions(table); });
    for (int d = 0; d < 3; ++d) {
        const int b = (d + 1) % 3, c2 = (d + 2) % 3;
        // Cells whose propagation reaches a neighbour's nodes, and their neighbours.
        MaskTree::Ptr gather;
        if (opt.propagation && d > 0) {
            tbb::enumerable_thread_specific<MaskTree> locals(false);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, syn.cells.size(), 1024), [&](const auto& r) {
                openvdb::tree::ValueAccessor<MaskTree> g(locals.local());
                MAcc reg(*marks.region[d]);
                for (size_t i = r.begin(); i != r.end(); ++i) {
                    const Coord& c = syn.cells[i];
                    if (!reg.isValueOn(c)) continue;
                    const Pattern& p = table[syn.pattern[i]];
                    if (!p.propagatedOnBoundary[sheetIndex(d, sideOf(c, d))].empty()) g.setValueOn(c);
                }
            });
            gather = std::make_shared<MaskTree>(false);
            for (MaskTree& t : locals) gather->topologyUnion(t);
            openvdb::tools::dilateActiveValues(*gather, 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                               openvdb::tools::IGNORE_TILES);
        }
        std::vector<uint32_t> next = syn.pattern;
        tbb::parallel_for(tbb::blocked_range<size_t>(0, syn.cells.size(), 256), [&](const auto& r) {
            MAcc regNow(*marks.region[d]), regNext(*marks.region[d + 1]), nodes(*marks.nodes[d]);
            std::unique_ptr<MAcc> parent, gat;
            if (dom.parentSplit) parent = std::make_unique<MAcc>(*dom.parentSplit);
            if (gather) gat = std::make_unique<MAcc>(*gather);
            IAcc idx(*syn.index.tree);
            auto inDomain = [&](const Coord& c) {
                for (int a = 0; a < 3; ++a)
                    if (c[a] < 0 || c[a] >= dom.cells[a]) return false;
                return !parent || parent->isValueOn(Coord(c.x() >> 1, c.y() >> 1, c.z() >> 1));
            };
            int64_t nThree = 0, nGather = 0;
            LocalTransitions& local = transitions.local();
            for (size_t i = r.begin(); i != r.end(); ++i) {
                const Coord c = syn.cells[i];
                // Not read by anyone, or not touched yet in this level.
                if (!made(d, c) || !regNext.isValueOn(c)) continue;
                const bool counted = !ownedCells || ownedCells->isInside(c);  // each cell by one rank
                const int side = sideOf(c, d);
                const int sheet = sheetIndex(d, side);
                const Pattern& P = table[syn.pattern[i]];
                TransitionInput in;
                in.pattern = syn.pattern[i];
                in.pass = uint8_t(d);
                in.side = int8_t(side);
                in.marks = PatternNodeBits(P.nodes.size());
                if (regNow.isValueOn(c)) {
                    // A region cell: its whole sheet face, plus its propagation.
                    in.marks |= P.sheet[sheet];
                    if (opt.propagation && d > 0) {
                        in.marks |= P.propagated[sheet];
                        if (gat && gat->isValueOn(c)) {
                            for (int dz = -1; dz <= 1; ++dz)
                                for (int dy = -1; dy <= 1; ++dy)
                                    for (int dx = -1; dx <= 1; ++dx) {
                                        if (!dx && !dy && !dz) continue;
                                        const Coord n = c + Coord(dx, dy, dz);
                                        int32_t j;
                                        if (!idx.probeValue(n, j) || !regNow.isValueOn(n)) continue;
                                        const Pattern& Q = table[syn.pattern[size_t(j)]];
                                        for (const Key& k : Q.propagatedOnBoundary[sheetIndex(d, sideOf(n, d))]) {
                                            const Key kc{k.x + dx * F, k.y + dy * F, k.z + dz * F};
                                            const int m = P.findNode(kc);
                                            if (m >= 0 && !in.marks.test(size_t(m))) {
                                                in.marks.set(size_t(m));
                                                nGather += counted;
                                            }
                                        }
                                    }
                        }
                    }
                } else {
                    // An untouched cube: the lattice marks of its sheet face, and the
                    // 3-templates beside it that reshape it.
                    if (!P.isCube) throw InternalError(coordStr(L, c) + ": not a cube outside the region");
                    const int face = sheet;
                    for (int k = 0; k < 4; ++k) {
                        const int v = kFace[face][k];
                        if (nodes.isValueOn(c + Coord(kCorner[v][0], kCorner[v][1], kCorner[v][2])))
                            in.marks.set(size_t(v));
                    }
                    const int p = c[d] | 1;
                    for (int a : {b, c2})
                        for (int sigma : {-1, 1}) {
                            Coord n = c;
                            n[a] += sigma;
                            if (!inDomain(n) || regNow.isValueOn(n)) continue;
                            const int fa = 3 - d - a;  // the shared edge's free axis
                            int count = 0;
                            Coord U;
                            for (int u = 0; u < 2; ++u)
                                for (int w = 0; w < 2; ++w) {
                                    Coord q = n;
                                    q[d] = p;
                                    q[a] = n[a] + u;
                                    q[fa] = n[fa] + w;
                                    if (nodes.isValueOn(q)) ++count;
                                    else U = q;
                                }
                            if (count != 3) continue;
                            const int shared = sigma > 0 ? c[a] + 1 : c[a];
                            if (U[a] != shared) continue;
                            MergeDesc md;
                            md.face = uint8_t(2 * a + (sigma > 0 ? 1 : 0));
                            md.uHigh = uint8_t(U[fa] == c[fa] + 1);
                            in.merges[in.nMerges++] = md;
                        }
                    int nm = 0;
                    for (int v = 0; v < 8; ++v) nm += in.marks.test(size_t(v));
                    if (nm == 3 && counted) ++nThree;
                }
                if (!in.marks.any()) continue;
                next[i] = local.apply(in);
            }
            threes.local() += nThree;
            gathered.local() += nGather;
        });
        syn.pattern = std::move(next);
    }
    stats.threeTemplates = threes.combine([](int64_t x, int64_t y) { return x + y; });
    stats.gatheredMarks = gathered.combine([](int64_t x, int64_t y) { return x + y; });

    // Every synthesized cell of R_L must have ended as its 8 children: decided once per
    // distinct pattern, checked per cell in parallel, the first offender reported.
    std::vector<uint8_t> eight(table.size());
    tbb::parallel_for(size_t(0), eight.size(), [&](size_t p) { eight[p] = isEightCubes(table[uint32_t(p)]); });
    const size_t bad = tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, syn.cells.size(), 4096), syn.cells.size(),
        [&](const auto& r, size_t first) {
            MAcc inSplit(split);
            for (size_t i = r.begin(); i != r.end() && i < first; ++i)
                if (!eight[syn.pattern[i]] && made(2, syn.cells[i]) && inSplit.isValueOn(syn.cells[i])) return i;
            return first;
        },
        [](size_t a, size_t b) { return std::min(a, b); });
    if (bad < syn.cells.size())
        throw InternalError(coordStr(L, syn.cells[bad]) + ", marked for 1-to-8 refinement, did not end as 8 cubes");
    return syn;
}

// --- assembly ----------------------------------------------------------------------

// A ghost cell's first node index where none is known: no neighbour sent its id, or it
// claims no node (never a valid index: a rank's nodes stay below UINT32_MAX).
constexpr uint32_t kUnsetId = UINT32_MAX;

struct FinalLevel {
    int L = 0;
    std::array<int64_t, 3> cells{};
    CellIndex slots;
    std::vector<uint32_t> pattern;   // per slot
    // Per slot: the index in this rank's arrays of the cell's first claimed node (a ghost
    // cell's nodes are indexed after the rank's own); kUnsetId where not known.
    std::vector<uint32_t> nodeBase;
    std::vector<int64_t> globalBase;  // distributed: per slot, that node's id in the whole mesh; -1 where not known
    std::vector<uint8_t> ownedLeaf;  // per leaf: this rank numbers and emits it
    std::vector<int64_t> leafNodeStart, leafHexStart;  // per owned leaf: global first ids
    std::vector<int64_t> leafNodeAt, leafHexAt;        // per owned leaf: position in this rank's arrays
    const MaskTree* split = nullptr;  // R_L, null at the last level
};

int flagsOf(const Coord& c, const std::array<int64_t, 3>& cells) {
    int f = 0;
    for (int a = 0; a < 3; ++a)
        if (c[a] == cells[a] - 1) f |= 1 << a;
    return f;
}

int64_t floorDiv(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

class Assembler {
public:
    Assembler(int N, std::vector<FinalLevel>& levels, const PatternTable& table, const Partition& part)
        : N_(N), shift_(unitShift(N)), levels_(levels), part_(part) {
        // The table is complete once synthesis is done: index it directly.
        for (size_t i = 0; i < table.size(); ++i) byId_.push_back(&table[uint32_t(i)]);
    }

    struct Accessors {
        std::vector<IAcc> slots;
        std::vector<std::unique_ptr<MAcc>> split;
        explicit Accessors(const std::vector<FinalLevel>& lv) {
            for (const FinalLevel& l : lv) {
                slots.emplace_back(*l.slots.tree);
                split.push_back(l.split ? std::make_unique<MAcc>(*l.split) : nullptr);
            }
        }
    };

    const Pattern& patternOf(const FinalLevel& lv, int32_t slot) const { return *byId_[lv.pattern[size_t(slot)]]; }

    Key globalKey(int L, const Coord& c, const Key& local) const {
        const int cs = shift_ - L, ls = N_ - L;
        // Multiplications, not shifts: a left shift of a negative value is undefined in C++17.
        const int64_t cu = int64_t(1) << cs, lu = int64_t(1) << ls;
        return {c.x() * cu + local.x * lu, c.y() * cu + local.y * lu, c.z() * cu + local.z * lu};
    }

    // Id of the node at global key g as claimed by its owner; -1 if the owner lacks it.
    int64_t ownerId(const Key& g, Accessors& acc) const {
        for (int L = 0; L <= N_; ++L) {
            const FinalLevel& lv = levels_[size_t(L)];
            const int cs = shift_ - L;
            Coord c;
            for (int a = 0; a < 3; ++a) c[a] = int(std::clamp<int64_t>(g[a] >> cs, 0, lv.cells[a] - 1));
            if (L < N_ && acc.split[size_t(L)]->isValueOn(c)) continue;
            int32_t slot;
            if (!acc.slots[size_t(L)].probeValue(c, slot)) return -1;
            return claimedAt(lv, slot, c, g);
        }
        return -1;
    }

    int64_t claimedAt(const FinalLevel& lv, int32_t slot, const Coord& c, const Key& g) const {
        const int cs = shift_ - lv.L, ls = N_ - lv.L;
        Key local;
        for (int a = 0; a < 3; ++a) {
            const int64_t lu = int64_t(1) << ls;
            const int64_t r = g[a] - int64_t(c[a]) * (int64_t(1) << cs);
            if (r % lu != 0) return -1;
            local[a] = r / lu;
        }
        const Pattern& P = patternOf(lv, slot);
        const int n = P.findNode(local);
        if (n < 0) return -1;
        const int32_t ci = P.claimedIndex[flagsOf(c, lv.cells)][size_t(n)];
        return ci < 0 ? -1 : int64_t(lv.nodeBase[size_t(slot)]) + ci;
    }

    // Id of node n of the pattern of (level, cell c, slot).
    int64_t nodeId(const FinalLevel& lv, int32_t slot, const Coord& c, const Pattern& P, int flags, uint16_t n,
                   Accessors& acc) const {
        const int64_t id = findNodeId(lv, slot, c, P, flags, n, acc);
        if (id >= int64_t(kUnsetId)) throwUnnumbered(lv.L, c, n);  // a ghost cell beyond what the neighbours sent
        return id;
    }

    int64_t findNodeId(const FinalLevel& lv, int32_t slot, const Coord& c, const Pattern& P, int flags, uint16_t n,
                       Accessors& acc) const {
        const int32_t ci = P.claimedIndex[flags][n];
        if (ci >= 0) return int64_t(lv.nodeBase[size_t(slot)]) + ci;
        const Key& k = P.nodes[n];
        // Usually a neighbour at the same level owns it.
        Coord nb = c;
        bool inGrid = true;
        for (int a = 0; a < 3; ++a) {
            nb[a] += int(floorDiv(k[a], F));
            inGrid = inGrid && nb[a] >= 0 && nb[a] < lv.cells[a];
        }
        const Key g = globalKey(lv.L, c, k);
        int32_t s2;
        if (inGrid && acc.slots[size_t(lv.L)].probeValue(nb, s2)) {
            const int64_t id = claimedAt(lv, s2, nb, g);
            if (id >= 0) return id;
        } else {
            const int64_t id = ownerId(g, acc);
            if (id >= 0) return id;
        }
        auto it = std::lower_bound(orphans_.begin(), orphans_.end(), g);
        if (it == orphans_.end() || *it != g)
            throw InternalError("assembly: no owner for node (" + std::to_string(double(k.x) / F) + "," +
                                std::to_string(double(k.y) / F) + "," + std::to_string(double(k.z) / F) +
                                ") of " + coordStr(lv.L, c) + (P.isCube ? " (cube)" : "") +
                                (P.reachesOut ? " (reaches out)" : ""));
        return orphanAt_ + int64_t(it - orphans_.begin());
    }

    void run(RefineOutput& out, PhaseClock& clock) {
        HexMesh& mesh = out.mesh;
        BigVector<float>& sj = out.scaledJacobian;
        const bool dist = part_.distributed();
        // 1. Claimed nodes and hexes per leaf; first ids in (level, leaf) order over every
        //    rank's leaves (core/partition.h), positions in this rank's arrays.
        std::vector<LeafCount> counts;
        for (FinalLevel& lv : levels_) {
            openvdb::tree::LeafManager<const Int32Tree> lm(*lv.slots.tree);
            const size_t nl = lm.leafCount();
            std::vector<int64_t> nodes(nl), hexes(nl);
            lv.ownedLeaf.assign(nl, 1);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, nl), [&](const auto& r) {
                for (size_t i = r.begin(); i != r.end(); ++i) {
                    const Coord o = lm.leaf(i).origin();
                    if (dist && !part_.owned().contains({int64_t(o.x()) >> lv.L, int64_t(o.y()) >> lv.L,
                                                         int64_t(o.z()) >> lv.L})) {
                        lv.ownedLeaf[i] = 0;
                        continue;
                    }
                    int64_t cn = 0, ch = 0;
                    for (auto it = lm.leaf(i).cbeginValueOn(); it; ++it) {
                        const Pattern& P = patternOf(lv, *it);
                        cn += int64_t(P.claimed[flagsOf(it.getCoord(), lv.cells)].size());
                        ch += int64_t(P.hexes.size());
                    }
                    nodes[i] = cn;
                    hexes[i] = ch;
                }
            });
            for (size_t i = 0; i < nl; ++i)
                if (lv.ownedLeaf[i]) counts.push_back({int32_t(lv.L), lm.leaf(i).origin(), nodes[i], hexes[i]});
        }
        LeafNumbering numbering = numberLeaves(part_, counts);
        const int64_t nodeTotal = numbering.nodes, hexTotal = numbering.hexes;
        // One process indexes its nodes in 32 bits; ranks index their own part in 32 bits
        // (checked below) and carry the whole mesh's ids in 64.
        if (!dist && (nodeTotal >= int64_t(UINT32_MAX) || hexTotal >= int64_t(UINT32_MAX)))
            throw InputError("the mesh would have more than 4 billion nodes or hexes; use a coarser cell size, or "
                             "run on several ranks (mpirun)");
        const int64_t idBase = dist ? part_.idOffset : 0;
        for (LeafStart& st : numbering.start) {
            st.node += idBase;
            st.hex += idBase;
        }
        int64_t localNodes = 0, localHexes = 0;
        {
            size_t k = 0;
            for (FinalLevel& lv : levels_) {
                const size_t nl = lv.ownedLeaf.size();
                lv.leafNodeStart.assign(nl, 0);
                lv.leafHexStart.assign(nl, 0);
                lv.leafNodeAt.assign(nl, 0);
                lv.leafHexAt.assign(nl, 0);
                for (size_t i = 0; i < nl; ++i) {
                    if (!lv.ownedLeaf[i]) continue;
                    const LeafCount& c = counts[k];
                    const LeafStart& st = numbering.start[k++];
                    lv.leafNodeStart[i] = st.node;
                    lv.leafHexStart[i] = st.hex;
                    lv.leafNodeAt[i] = localNodes;
                    lv.leafHexAt[i] = localHexes;
                    if (dist) {
                        addRun(out.nodeRuns, st.node, localNodes, c.nodes);
                        addRun(out.hexRuns, st.hex, localHexes, c.hexes);
                    }
                    localNodes += c.nodes;
                    localHexes += c.hexes;
                }
            }
        }

        // 2. Each cell's first node index and (distributed) id; a ghost cell's id from the
        //    rank that owns it. One rank: the index is the id.
        for (FinalLevel& lv : levels_) {
            lv.nodeBase.assign(size_t(lv.slots.size), kUnsetId);
            if (dist) lv.globalBase.assign(size_t(lv.slots.size), -1);
            openvdb::tree::LeafManager<const Int32Tree> lm(*lv.slots.tree);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, lm.leafCount()), [&](const auto& r) {
                for (size_t i = r.begin(); i != r.end(); ++i) {
                    if (!lv.ownedLeaf[i]) continue;
                    int64_t at = lv.leafNodeAt[i], id = lv.leafNodeStart[i];
                    for (auto it = lm.leaf(i).cbeginValueOn(); it; ++it) {
                        lv.nodeBase[size_t(*it)] = uint32_t(at);
                        if (dist) lv.globalBase[size_t(*it)] = id;
                        const int64_t n = int64_t(patternOf(lv, *it).claimed[flagsOf(it.getCoord(), lv.cells)].size());
                        at += n;
                        id += n;
                    }
                }
            });
            // A node is owned at most one base cell away from the cells that use it.
            if (dist) exchangeCellValues(part_, lv.L, *lv.slots.tree, lv.globalBase, 1);
        }

        // 3. Orphans: nodes whose box owner does not have them (around 3-template
        //    merges, where a neighbour's hex reaches into the cell). Found from the
        //    synthesized cells, numbered after all others in key order.
        tbb::enumerable_thread_specific<std::vector<Key>> found;
        for (FinalLevel& lv : levels_) {
            openvdb::tree::LeafManager<const Int32Tree> lm(*lv.slots.tree);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, lm.leafCount()), [&](const auto& r) {
                Accessors acc(levels_);
                auto& out = found.local();
                for (size_t i = r.begin(); i != r.end(); ++i) {
                    if (!lv.ownedLeaf[i]) continue;
                    for (auto it = lm.leaf(i).cbeginValueOn(); it; ++it) {
                        const Pattern& P = patternOf(lv, *it);
                        // Only a 3-template merge leaves a node without its box owner
                        // (the wedge it hands to A and B), and every such node belongs to
                        // a pattern reaching out of its own box.
                        if (!P.reachesOut) continue;
                        const Coord c = it.getCoord();
                        const int flags = flagsOf(c, lv.cells);
                        for (size_t n = 0; n < P.nodes.size(); ++n) {
                            if (P.claimedIndex[flags][n] >= 0) continue;
                            const Key g = globalKey(lv.L, c, P.nodes[n]);
                            if (ownerId(g, acc) < 0) out.push_back(g);
                        }
                    }
                }
            });
        }
        {
            std::vector<Key> mine;
            for (auto& v : found) mine.insert(mine.end(), v.begin(), v.end());
            orphans_ = unionOfKeys(part_, std::move(mine));
        }
        orphanBase_ = idBase + nodeTotal;
        if (!dist && nodeTotal + int64_t(orphans_.size()) >= int64_t(UINT32_MAX))
            throw InputError("the mesh would have more than 4 billion nodes; use a coarser cell size, or run on "
                             "several ranks (mpirun)");
        out.totalNodes = nodeTotal + int64_t(orphans_.size());
        out.orphanBase = orphanBase_;
        out.totalHexes = hexTotal;
        const bool holdsOrphans = part_.rank == 0;
        // 3b. Indices after the rank's own nodes for the nodes other ranks number: the
        //     ghost cells' (ids sent in step 2) and the orphans (rank 0 holds them). Only
        //     those a hex here uses stay (step 6).
        const int64_t ownEnd = localNodes + (holdsOrphans ? int64_t(orphans_.size()) : 0);
        orphanAt_ = localNodes;
        candidates_.clear();
        int64_t localEnd = ownEnd;
        if (dist) {
            if (!holdsOrphans && !orphans_.empty()) {
                orphanAt_ = localEnd;
                candidates_.push_back({localEnd, orphanBase_, int64_t(orphans_.size()), -1, 0, Coord()});
                localEnd += int64_t(orphans_.size());
            }
            for (FinalLevel& lv : levels_) {
                openvdb::tree::LeafManager<const Int32Tree> lm(*lv.slots.tree);
                for (size_t i = 0; i < lm.leafCount(); ++i) {
                    if (lv.ownedLeaf[i]) continue;
                    for (auto it = lm.leaf(i).cbeginValueOn(); it; ++it) {
                        const int64_t id = lv.globalBase[size_t(*it)];
                        if (id < 0) continue;
                        const int64_t n =
                            int64_t(patternOf(lv, *it).claimed[flagsOf(it.getCoord(), lv.cells)].size());
                        if (n == 0) continue;
                        lv.nodeBase[size_t(*it)] = uint32_t(std::min<int64_t>(localEnd, kUnsetId));
                        candidates_.push_back({localEnd, id, n, lv.L, *it, it.getCoord()});
                        localEnd += n;
                    }
                }
            }
            // The FE stages index a rank's hexes in 32 bits too.
            if (localEnd >= int64_t(kUnsetId) || localHexes >= int64_t(UINT32_MAX))
                throw InputError("rank " + std::to_string(part_.rank) + "'s part of the mesh would have more than "
                                 "4 billion nodes or hexes; run on more ranks, or use a coarser cell size");
        }

        // 4. Node keys, written once in parallel; rank 0 holds the orphans. A rank's array
        //    has room for the other ranks' nodes its hexes use (step 6): its piece
        //    (dist/piece.h) merges them in there, in place. Room not used is not touched.
        if (dist) mesh.nodes.reserve(size_t(localEnd));
        mesh.nodes.resize(size_t(localNodes) + (holdsOrphans ? orphans_.size() : 0));
        if (holdsOrphans) {
            std::copy(orphans_.begin(), orphans_.end(), mesh.nodes.begin() + localNodes);
            if (dist) addRun(out.nodeRuns, orphanBase_, localNodes, int64_t(orphans_.size()));
        }
        for (FinalLevel& lv : levels_) {
            openvdb::tree::LeafManager<const Int32Tree> lm(*lv.slots.tree);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, lm.leafCount()), [&](const auto& r) {
                for (size_t i = r.begin(); i != r.end(); ++i) {
                    if (!lv.ownedLeaf[i]) continue;
                    int64_t next = lv.leafNodeAt[i];
                    for (auto it = lm.leaf(i).cbeginValueOn(); it; ++it) {
                        const Coord c = it.getCoord();
                        const Pattern& P = patternOf(lv, *it);
                        for (uint16_t n : P.claimed[flagsOf(c, lv.cells)])
                            mesh.nodes[size_t(next++)] = globalKey(lv.L, c, P.nodes[n]);
                    }
                }
            });
        }
        clock.lap("assembly: nodes");

        // 5. Hexes.
        mesh.hexes.resize(size_t(localHexes));
        mesh.level.resize(size_t(localHexes));
        mesh.origin.resize(size_t(localHexes));
        sj.resize(size_t(localHexes));
        // Ghost cells (a distributed run) may lack a first node id: checked there only,
        // so that the serial loop carries no test for what cannot happen in it.
        auto buildHexes = [&](auto checked) {
            for (FinalLevel& lv : levels_) {
                openvdb::tree::LeafManager<const Int32Tree> lm(*lv.slots.tree);
                tbb::parallel_for(tbb::blocked_range<size_t>(0, lm.leafCount()), [&](const auto& r) {
                    Accessors acc(levels_);
                    std::array<int32_t, 9 * 9 * 9> halo;  // slots of the leaf and its upper neighbours
                    for (size_t i = r.begin(); i != r.end(); ++i) {
                        if (!lv.ownedLeaf[i]) continue;
                        const auto& leaf = lm.leaf(i);
                        const Coord o = leaf.origin();
                        for (int z = 0; z < 9; ++z)
                            for (int y = 0; y < 9; ++y)
                                for (int x = 0; x < 9; ++x) {
                                    int32_t s = -1;
                                    if (x < 8 && y < 8 && z < 8) {
                                        const auto off = Int32Tree::LeafNodeType::coordToOffset(Coord(x, y, z));
                                        if (leaf.isValueOn(off)) s = leaf.getValue(off);
                                    } else {
                                        acc.slots[size_t(lv.L)].probeValue(o + Coord(x, y, z), s);
                                    }
                                    halo[size_t(x + 9 * (y + 9 * z))] = s;
                                }
                        int64_t h = lv.leafHexAt[i];
                        for (auto it = leaf.cbeginValueOn(); it; ++it) {
                            const Coord c = it.getCoord();
                            const int32_t slot = *it;
                            const Pattern& P = patternOf(lv, slot);
                            const int flags = flagsOf(c, lv.cells);
                            const Coord lc = c - o;
                            for (size_t k = 0; k < P.hexes.size(); ++k, ++h) {
                                auto& conn = mesh.hexes[size_t(h)];
                                for (int v = 0; v < 8; ++v) {
                                    const uint16_t n = P.hexes[k][v];
                                    if (P.isCube && P.claimedIndex[flags][n] < 0) {
                                        // A cube's corner is the min corner of the cell beyond it;
                                        // if that cell is a cube of this level, it owns the node
                                        // as its first.
                                        const int32_t sn = halo[size_t(lc.x() + kCorner[n][0] +
                                                                       9 * (lc.y() + kCorner[n][1] +
                                                                            9 * (lc.z() + kCorner[n][2])))];
                                        if (sn >= 0 && patternOf(lv, sn).isCube) {
                                            conn[v] = lv.nodeBase[size_t(sn)];
                                            if constexpr (decltype(checked)::value)
                                                if (conn[v] == kUnsetId) throwUnnumbered(lv.L, c, n);
                                            continue;
                                        }
                                    }
                                    conn[v] = uint32_t(decltype(checked)::value ? nodeId(lv, slot, c, P, flags, n, acc)
                                                                                : findNodeId(lv, slot, c, P, flags, n, acc));
                                }
                                mesh.level[size_t(h)] = uint8_t(lv.L);
                                mesh.origin[size_t(h)] = P.origin[k];
                                sj[size_t(h)] = P.sj[k];
                            }
                        }
                    }
                });
            }
        };
        if (dist) buildHexes(std::true_type{});
        else buildHexes(std::false_type{});
        clock.lap("assembly: hexes");
        if (dist) keepForeignNodes(out, size_t(ownEnd), size_t(localEnd));
    }

    // 6. Of the other ranks' nodes indexed in step 3b, the ones this rank's hexes use:
    //    their ids (ascending) and keys, indexed right after the rank's own nodes.
    void keepForeignNodes(RefineOutput& out, size_t ownEnd, size_t localEnd) const {
        std::vector<uint8_t> used(localEnd - ownEnd, 0);
        for (const auto& hex : out.mesh.hexes)  // one pass, no atomics: the marks are bytes
            for (uint32_t n : hex)
                if (n >= ownEnd) {
                    if (n >= localEnd) throw InternalError("assembly: a hex of rank " + std::to_string(part_.rank) +
                                                           " uses a node index past its nodes");
                    used[n - ownEnd] = 1;
                }
        struct Foreign {
            int64_t id;
            uint32_t index;  // step 3b's
            Key key;
        };
        std::vector<Foreign> kept;
        for (const Candidates& c : candidates_)
            for (int64_t k = 0; k < c.count; ++k) {
                const size_t at = size_t(c.local + k);
                if (!used[at - ownEnd]) continue;
                Key key;
                if (c.level < 0) {
                    key = orphans_[size_t(k)];
                } else {
                    const FinalLevel& lv = levels_[size_t(c.level)];
                    const Pattern& P = patternOf(lv, c.slot);
                    key = globalKey(lv.L, c.cell, P.nodes[P.claimed[flagsOf(c.cell, lv.cells)][size_t(k)]]);
                }
                kept.push_back({c.id + k, uint32_t(at), key});
            }
        std::sort(kept.begin(), kept.end(), [](const Foreign& a, const Foreign& b) { return a.id < b.id; });
        std::vector<uint32_t> to(localEnd - ownEnd, kUnsetId);
        out.foreignIds.resize(kept.size());
        out.foreignKeys.resize(kept.size());
        for (size_t j = 0; j < kept.size(); ++j) {
            if (j > 0 && kept[j].id == kept[j - 1].id)
                throw InternalError("assembly: rank " + std::to_string(part_.rank) + " indexes node " +
                                    std::to_string(kept[j].id) + " twice");
            to[kept[j].index - ownEnd] = uint32_t(ownEnd + j);
            out.foreignIds[j] = kept[j].id;
            out.foreignKeys[j] = kept[j].key;
        }
        tbb::parallel_for(tbb::blocked_range<size_t>(0, out.mesh.hexes.size()), [&](const auto& r) {
            for (size_t h = r.begin(); h != r.end(); ++h)
                for (uint32_t& n : out.mesh.hexes[h])
                    if (n >= ownEnd) n = to[n - ownEnd];
        });
    }

private:
    // A run of step 3b's indices: a ghost cell's claimed nodes, or (level -1) the orphans.
    struct Candidates {
        int64_t local, id, count;
        int level;
        int32_t slot;
        Coord cell;
    };

    static void addRun(std::vector<IdRun>& runs, int64_t global, int64_t local, int64_t count) {
        if (count == 0) return;
        if (!runs.empty() && runs.back().global + runs.back().count == global &&
            runs.back().local + runs.back().count == local) {
            runs.back().count += count;
            return;
        }
        runs.push_back({global, local, count});
    }

    int N_, shift_;
    std::vector<FinalLevel>& levels_;
    const Partition& part_;
    std::vector<const Pattern*> byId_;
    std::vector<Key> orphans_;
    int64_t orphanBase_ = 0;  // the first orphan's id in the whole mesh
    int64_t orphanAt_ = 0;    // and its index on this rank
    std::vector<Candidates> candidates_;
};

// The level stats of every rank added up (each counted its owned cells and nodes).
void sumStats(Comm& comm, std::vector<LevelStats>& levels) {
    std::vector<int64_t> v;
    for (const LevelStats& l : levels) {
        v.insert(v.end(), {l.regionCells, l.finalCells, l.threeTemplates, l.fixupMarks, l.propagatedMarks,
                           l.gatheredMarks, l.retemplateViolations});
        v.insert(v.end(), l.markedNodes.begin(), l.markedNodes.end());
        v.insert(v.end(), l.templatedCells.begin(), l.templatedCells.end());
    }
    comm.sum(v);
    size_t k = 0;
    for (LevelStats& l : levels) {
        for (int64_t* f : {&l.regionCells, &l.finalCells, &l.threeTemplates, &l.fixupMarks, &l.propagatedMarks,
                           &l.gatheredMarks, &l.retemplateViolations})
            *f = v[k++];
        for (auto& x : l.markedNodes) x = v[k++];
        for (auto& x : l.templatedCells) x = v[k++];
    }
}

RefineOutput refineImpl(const GridSpec& grid, const RefinementTargets& targetsIn, const RefineOptions& opt,
                        RefineArtifacts* artifacts, const Partition& part) {
    RefineOutput out;
    RefineReport& rep = out.report;
    PhaseClock clock(rep);
    const bool dist = part.distributed();
    // A rank computes the regions from the targets of its ghost box grown by the
    // regions' own depth, so that they are exact over the whole ghost, and then keeps
    // them over the ghost only (core/partition.h).
    RefinementTargets clipped;
    if (dist) {
        const int64_t beyond = part.regionsBeyondGhost >= 0
                                   ? part.regionsBeyondGhost
                                   : regionsExactDepth(targetsIn.levels(), opt.paddingFineLayers);
        const CellBox seen = grown(part.ghost(), beyond, part.dims);
        for (int L = 0; L < targetsIn.levels(); ++L)
            clipped.split.push_back(clippedTo(*targetsIn.split[size_t(L)], cellBoxAt(seen, L)));
    }
    LevelRegions regions = computeRegions(grid, dist ? clipped : targetsIn, opt.paddingFineLayers);
    if (dist)
        for (int L = 0; L < regions.levels; ++L) {
            const CoordBBox ghost = cellBoxAt(part.ghost(L), L);
            regions.split[size_t(L)] = clippedTo(*regions.split[size_t(L)], ghost);
            regions.required[size_t(L)] = clippedTo(*regions.required[size_t(L)], ghost);
        }
    const int N = regions.levels;
    clock.lap("regions");

    PatternTable table(opt);
    std::vector<FinalLevel> finals(size_t(N + 1));
    std::vector<LevelMarks> allMarks;
    MaskTree::Ptr domainCells;  // D_L, over the rank's owned and ghost cells
    {
        domainCells = std::make_shared<MaskTree>(false);
        const CellBox have = dist ? part.ghost() : part.owned();
        if (!have.empty()) domainCells->fill(cellBoxAt(have, 0), true, true);
    }
    auto progress = [&](const std::string& stage, double f) {
        if (opt.progress) opt.progress(stage, f);
    };
    auto ownedCount = [&](const MaskTree& t, int L) {
        return dist ? countIn(t, cellBoxAt(part.owned(), L)) : activeCount(t);
    };
    for (int L = 0; L <= N; ++L) {
        progress("level " + std::to_string(L) + " of " + std::to_string(N), 0.8 * double(L) / double(N + 1));
        rep.levels.emplace_back();
        LevelStats& stats = rep.levels.back();
        LevelDomain dom;
        for (int a = 0; a < 3; ++a) dom.cells[a] = grid.dims[a] << L;
        dom.parentSplit = L > 0 ? regions.split[size_t(L - 1)].get() : nullptr;
        dom.level = L;
        dom.part = &part;
        const CoordBBox ownedCells = cellBoxAt(part.owned(), L);
        FinalLevel& fl = finals[size_t(L)];
        fl.L = L;
        fl.cells = dom.cells;
        const uint32_t cube = table.cube(L == 0);
        auto finalCells = voxelizedCopy(*domainCells);
        Synthesis syn;
        if (L < N) {
            const MaskTree& split = *regions.split[size_t(L)];
            fl.split = &split;
            LevelMarks marks = markLevel(dom, split, opt);
            stats.regionCells = ownedCount(split, L);
            for (int d = 0; d < 3; ++d) {
                stats.markedNodes[d] = dist ? countIn(*marks.nodes[d], ownedNodesAt(part.owned(), L, part.dims))
                                            : int64_t(marks.nodes[d]->activeVoxelCount());
                stats.templatedCells[d] = ownedCount(*marks.region[d + 1], L);
            }
            stats.fixupMarks = marks.fixupMarks;
            stats.fixupRounds = marks.fixupRounds;
            stats.retemplateViolations = marks.retemplateViolations;
            // The padding guarantees a level never touches the previous level's hexes;
            // if it did, the mesh would not be conformal. Never hand such a mesh out.
            const int64_t violations = dist ? part.comm->sum(marks.retemplateViolations) : marks.retemplateViolations;
            if (violations > 0 && opt.paddingFineLayers >= 3)
                throw InternalError("level " + std::to_string(L) + " marks " + std::to_string(violations) +
                                    " nodes of the previous level's hexes (its padding failed)");
            clock.lap("marking");
            syn = synthesizeLevel(L, dom, marks, split, table, opt, stats, dist ? &ownedCells : nullptr);
            clock.lap("synthesis");
            finalCells->topologyDifference(split);
            allMarks.push_back(std::move(marks));
        }
        fl.slots = buildIndex(*finalCells);
        stats.finalCells = dist ? ownedCount(*finalCells, L) : fl.slots.size;
        fl.pattern.assign(size_t(fl.slots.size), cube);
        if (!syn.cells.empty()) {
            IAcc slotAcc(*fl.slots.tree);
            tbb::parallel_for(tbb::blocked_range<size_t>(0, syn.cells.size()), [&](const auto& r) {
                IAcc sa(*fl.slots.tree);
                for (size_t i = r.begin(); i != r.end(); ++i) {
                    int32_t s;
                    if (sa.probeValue(syn.cells[i], s)) fl.pattern[size_t(s)] = syn.pattern[i];
                }
            });
        }
        if (L < N) {
            domainCells = upsample(*regions.split[size_t(L)]);
            if (dist && part.ghostCellsAt(L + 1) < part.ghostCellsAt(L))  // the finer level's thinner ghost
                domainCells = clippedTo(*domainCells, cellBoxAt(part.ghost(L + 1), L + 1));
        }
        clock.lap("assembly: cells");
    }

    out.mesh.grid = grid;
    out.mesh.unitShift = unitShift(N);
    progress("assembly", 0.8);
    Assembler(N, finals, table, part).run(out, clock);
    progress("assembly", 1.0);
    if (dist) sumStats(*part.comm, rep.levels);
    if (artifacts) {
        artifacts->regions = std::move(regions);
        artifacts->marks = std::move(allMarks);
    }
    return out;
}

}  // namespace

namespace {

template <typename Fn>
RefineOutput inArena(int threads, Fn&& fn) {
    if (threads <= 0) return fn();
    tbb::task_arena arena(threads);
    RefineOutput out;
    arena.execute([&] { out = fn(); });
    return out;
}

}  // namespace

RefineOutput refine(const GridSpec& grid, const Int32Tree& baseLevels, const RefineOptions& opt,
                    RefineArtifacts* artifacts) {
    const Partition whole = Partition::whole(grid.dims);
    return inArena(opt.threads,
                   [&] { return refineImpl(grid, targetsFromBaseLevels(baseLevels), opt, artifacts, whole); });
}

RefineOutput refine(const GridSpec& grid, const RefinementTargets& targets, const RefineOptions& opt,
                    RefineArtifacts* artifacts, const Partition* part) {
    const Partition whole = Partition::whole(grid.dims);
    return inArena(opt.threads, [&] { return refineImpl(grid, targets, opt, artifacts, part ? *part : whole); });
}

double processCpuSeconds() {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

Int32Tree::Ptr targetsFromDense(const GridSpec& grid, const std::vector<uint8_t>& targets) {
    auto t = std::make_shared<Int32Tree>(0);
    openvdb::tree::ValueAccessor<Int32Tree> acc(*t);
    for (int64_t k = 0; k < grid.dims[2]; ++k)
        for (int64_t j = 0; j < grid.dims[1]; ++j)
            for (int64_t i = 0; i < grid.dims[0]; ++i) {
                const uint8_t v = targets[size_t(i + grid.dims[0] * (j + grid.dims[1] * k))];
                if (v) acc.setValue(Coord(int(i), int(j), int(k)), int32_t(v));
            }
    return t;
}

}  // namespace hexrefine
