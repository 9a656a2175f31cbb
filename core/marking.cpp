#include "core/marking.h"

#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/combinable.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

namespace hexrefine {

namespace {

using Acc = openvdb::tree::ValueAccessor<const MaskTree>;
using WAcc = openvdb::tree::ValueAccessor<MaskTree>;

Coord make(int d, int64_t pd, int64_t pb, int64_t pc) {
    int v[3];
    v[d] = int(pd);
    v[(d + 1) % 3] = int(pb);
    v[(d + 2) % 3] = int(pc);
    return Coord(v[0], v[1], v[2]);
}

MaskTree::Ptr mergeLocals(tbb::enumerable_thread_specific<MaskTree>& locals) {
    auto out = std::make_shared<MaskTree>(false);
    for (MaskTree& t : locals) out->topologyUnion(t);
    return out;
}

class Pass {
public:
    // `near`, on a rank: the nodes whose marks it computes (its own, and those within one
    // node, whose faces reach them). The others' marks are received (core/partition.h).
    Pass(const LevelDomain& dom, int d, const RefineOptions& opt, const CoordBBox* near)
        : dom_(dom), d_(d), opt_(opt), near_(near) {
        b_ = (d + 1) % 3;
        c_ = (d + 2) % 3;
    }

    // Whether a leaf or a voxel holds work for this rank (a region cell c marks the nodes
    // of its face, c to c + 1; a candidate node n the corners of the faces around it,
    // n - 1 to n + 1).
    bool near(const CoordBBox& leafBox) const { return !near_ || near_->hasOverlap(leafBox); }
    bool near(const Coord& c) const { return !near_ || near_->isInside(c); }

    bool cellInDomain(const Coord& c, Acc* parent) const {
        for (int a = 0; a < 3; ++a)
            if (c[a] < 0 || c[a] >= dom_.cells[a]) return false;
        if (!dom_.parentSplit) return true;
        return parent->isValueOn(Coord(c.x() >> 1, c.y() >> 1, c.z() >> 1));
    }

    // The sheet face on plane p (odd) whose lower in-plane corner is (fb, fc): exists if
    // a cell on either side does (at the one-sided boundary plane only the lower one).
    bool faceExists(int64_t p, int64_t fb, int64_t fc, Acc* parent) const {
        if (p == dom_.cells[d_] && !opt_.oneSidedBoundaryPlane) return false;
        return cellInDomain(make(d_, p - 1, fb, fc), parent);
    }

    // Corners of a face in loop order.
    void corners(int64_t p, int64_t fb, int64_t fc, Coord out[4]) const {
        out[0] = make(d_, p, fb, fc);
        out[1] = make(d_, p, fb + 1, fc);
        out[2] = make(d_, p, fb + 1, fc + 1);
        out[3] = make(d_, p, fb, fc + 1);
    }

    int count(int64_t p, int64_t fb, int64_t fc, Acc& nodes, int* unmarked) const {
        Coord q[4];
        corners(p, fb, fc, q);
        int n = 0;
        for (int k = 0; k < 4; ++k) {
            if (nodes.isValueOn(q[k])) ++n;
            else if (unmarked) *unmarked = k;
        }
        return n;
    }

    // Fix-up rules on one face; new marks go to `add`.
    void fixFace(int64_t p, int64_t fb, int64_t fc, Acc& nodes, Acc* parent, WAcc& add) const {
        if (!faceExists(p, fb, fc, parent)) return;
        int u = -1;
        const int n = count(p, fb, fc, nodes, &u);
        if (n != 2 && n != 3) return;
        Coord q[4];
        corners(p, fb, fc, q);
        if (n == 2) {
            if (nodes.isValueOn(q[0]) == nodes.isValueOn(q[2]))  // marks on a diagonal
                for (int k = 0; k < 4; ++k)
                    if (!nodes.isValueOn(q[k])) add.setValueOn(q[k]);
            return;
        }
        // n == 3, unmarked corner q[u]: look across its two edges.
        const Coord U = q[u];
        const int64_t ub = U[b_], uc = U[c_];
        // Edge along b (to the corner that differs in b): the face across it differs in c.
        const int64_t acrossC = (uc == fc) ? fc - 1 : fc + 1;
        const int64_t acrossB = (ub == fb) ? fb - 1 : fb + 1;
        bool mark = false;
        int u2 = -1;
        if (faceExists(p, fb, acrossC, parent) && count(p, fb, acrossC, nodes, &u2) == 3) mark = true;
        if (faceExists(p, acrossB, fc, parent) && count(p, acrossB, fc, nodes, &u2) == 3) mark = true;
        if (opt_.boundaryThreeTemplateRule) {
            // The 3-template's face toward A or B lies on the domain boundary.
            if (uc == 0 || uc == dom_.cells[c_]) mark = true;
            if (ub == 0 || ub == dom_.cells[b_]) mark = true;
        }
        if (mark) add.setValueOn(U);
    }

    MaskTree::Ptr initialMarks(const MaskTree& region) const {
        openvdb::tree::LeafManager<const MaskTree> lm(region);
        tbb::enumerable_thread_specific<MaskTree> locals(false);
        tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
            WAcc acc(locals.local());
            for (auto leaf = range.begin(); leaf; ++leaf) {
                if (!near(leaf->getNodeBoundingBox())) continue;
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const Coord c = it.getCoord();
                    if (!near(c)) continue;
                    const int64_t p = c[d_] | 1;
                    if (p == dom_.cells[d_] && !opt_.oneSidedBoundaryPlane) continue;
                    for (int db = 0; db < 2; ++db)
                        for (int dc = 0; dc < 2; ++dc) acc.setValueOn(make(d_, p, c[b_] + db, c[c_] + dc));
                }
            }
        });
        return mergeLocals(locals);
    }

    // One Jacobi round over the faces around `candidates`; returns the new marks.
    MaskTree::Ptr fixRound(const MaskTree& nodes, const MaskTree& candidates) const {
        openvdb::tree::LeafManager<const MaskTree> lm(candidates);
        tbb::enumerable_thread_specific<MaskTree> locals(false);
        tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
            Acc acc(nodes);
            std::unique_ptr<Acc> parent;
            if (dom_.parentSplit) parent = std::make_unique<Acc>(*dom_.parentSplit);
            WAcc add(locals.local());
            for (auto leaf = range.begin(); leaf; ++leaf) {
                if (!near(leaf->getNodeBoundingBox())) continue;
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const Coord n = it.getCoord();
                    if (!(n[d_] & 1) || !near(n)) continue;
                    for (int db = -1; db <= 0; ++db)
                        for (int dc = -1; dc <= 0; ++dc)
                            fixFace(n[d_], n[b_] + db, n[c_] + dc, acc, parent.get(), add);
                }
            }
        });
        auto out = mergeLocals(locals);
        out->topologyDifference(nodes);
        return out;
    }

    // Cells with a marked node on their sheet face.
    MaskTree::Ptr touchedCells(const MaskTree& nodes) const {
        openvdb::tree::LeafManager<const MaskTree> lm(nodes);
        tbb::enumerable_thread_specific<MaskTree> locals(false);
        tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
            std::unique_ptr<Acc> parent;
            if (dom_.parentSplit) parent = std::make_unique<Acc>(*dom_.parentSplit);
            WAcc acc(locals.local());
            for (auto leaf = range.begin(); leaf; ++leaf)
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const Coord n = it.getCoord();
                    for (int side = -1; side <= 0; ++side)
                        for (int db = -1; db <= 0; ++db)
                            for (int dc = -1; dc <= 0; ++dc) {
                                const Coord c = make(d_, n[d_] + side, n[b_] + db, n[c_] + dc);
                                if (cellInDomain(c, parent.get())) acc.setValueOn(c);
                            }
                }
        });
        return mergeLocals(locals);
    }

    // Marked nodes that previous-level hexes own (on the boundary of this level's cells).
    int64_t violations(const MaskTree& nodes, const CoordBBox* owned) const {
        if (!dom_.parentSplit) return 0;
        openvdb::tree::LeafManager<const MaskTree> lm(nodes);
        tbb::combinable<int64_t> total([] { return int64_t(0); });
        tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
            Acc parent(*dom_.parentSplit);
            int64_t n = 0;
            for (auto leaf = range.begin(); leaf; ++leaf)
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const Coord k = it.getCoord();
                    if (owned && !owned->isInside(k)) continue;
                    bool in = false, out = false;
                    for (int dz = -1; dz <= 0; ++dz)
                        for (int dy = -1; dy <= 0; ++dy)
                            for (int dx = -1; dx <= 0; ++dx) {
                                const Coord c = k + Coord(dx, dy, dz);
                                bool inGrid = true;
                                for (int a = 0; a < 3; ++a) inGrid = inGrid && c[a] >= 0 && c[a] < dom_.cells[a];
                                if (!inGrid) continue;
                                (cellInDomain(c, &parent) ? in : out) = true;
                            }
                    if (in && out) ++n;
                }
            total.local() += n;
        });
        return total.combine([](int64_t a, int64_t b) { return a + b; });
    }

private:
    const LevelDomain& dom_;
    int d_, b_, c_;
    const RefineOptions& opt_;
    const CoordBBox* near_;
};

}  // namespace

LevelMarks markLevel(const LevelDomain& domain, const MaskTree& split, const RefineOptions& options) {
    LevelMarks out;
    out.region[0] = std::make_shared<MaskTree>(split);
    if (out.region[0]->hasActiveTiles()) out.region[0]->voxelizeActiveTiles();
    const bool dist = domain.part && domain.part->distributed();
    const CoordBBox ownedNodes =
        dist ? ownedNodesAt(domain.part->owned(), domain.level, domain.part->dims) : CoordBBox();
    auto owned = [&](const MaskTree& nodes) {
        return dist ? countIn(nodes, ownedNodes) : int64_t(nodes.activeVoxelCount());
    };
    CoordBBox near = ownedNodes;
    near.expand(1);
    for (int d = 0; d < 3; ++d) {
        Pass pass(domain, d, options, dist ? &near : nullptr);
        MaskTree::Ptr nodes = pass.initialMarks(*out.region[d]);
        std::unique_ptr<MarkSync> sync;
        if (dist) {
            sync = std::make_unique<MarkSync>(*domain.part, domain.level);
            sync->initial(*nodes);
        }
        const int64_t before = owned(*nodes);
        MaskTree::Ptr candidates = std::make_shared<MaskTree>(*nodes);
        for (;;) {
            ++out.fixupRounds;
            MaskTree::Ptr add = pass.fixRound(*nodes, *candidates);
            if (sync) {
                // The owned part of add, and the neighbours' (every rank ends together).
                if (!sync->round(*nodes, add)) break;
            } else {
                if (add->empty()) break;
                nodes->topologyUnion(*add);
            }
            // Only faces near the new marks can change: look there next round.
            candidates = add;
            openvdb::tools::dilateActiveValues(*candidates, 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                               openvdb::tools::IGNORE_TILES);
            candidates->topologyIntersection(*nodes);
        }
        out.fixupMarks += owned(*nodes) - before;
        out.retemplateViolations += pass.violations(*nodes, dist ? &ownedNodes : nullptr);
        auto next = std::make_shared<MaskTree>(*out.region[d]);
        next->topologyUnion(*pass.touchedCells(*nodes));
        out.region[d + 1] = next;
        out.nodes[d] = nodes;
    }
    return out;
}

}  // namespace hexrefine
