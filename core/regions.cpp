#include "core/regions.h"

#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>

namespace hexrefine {

namespace {

using MaskLeaf = MaskTree::LeafNodeType;

template <typename TreeT>
typename TreeT::Ptr voxelized(const TreeT& t) {
    auto c = std::make_shared<TreeT>(t);
    if (c->hasActiveTiles()) c->voxelizeActiveTiles();
    return c;
}

MaskTree::Ptr mergeLocals(tbb::enumerable_thread_specific<MaskTree>& locals) {
    auto out = std::make_shared<MaskTree>(false);
    for (MaskTree& t : locals) out->merge(t, openvdb::MERGE_ACTIVE_STATES);
    return out;
}

// Keep only the cells inside `box`. (Tree::clip on a MaskTree leaves leaves that the
// mask dilation then misreads, so intersect with a box of active tiles instead.)
void clipToBox(MaskTree& t, const CoordBBox& box) {
    CoordBBox have;
    if (!t.evalActiveVoxelBoundingBox(have) || box.isInside(have)) return;
    MaskTree keep(false);
    keep.fill(box, true, true);
    t.topologyIntersection(keep);
}

}  // namespace

int64_t activeCount(const MaskTree& t) { return int64_t(t.activeVoxelCount()); }

MaskTree::Ptr upsample(const MaskTree& cells) {
    auto in = voxelized(cells);
    openvdb::tree::LeafManager<const MaskTree> lm(*in);
    tbb::enumerable_thread_specific<MaskTree> locals(false);
    tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
        MaskTree& local = locals.local();
        for (auto leaf = range.begin(); leaf; ++leaf) {
            const Coord o = leaf->origin();
            // The 8 output leaves of this input leaf, one per octant of it.
            MaskLeaf* out[8] = {nullptr};
            for (auto it = leaf->cbeginValueOn(); it; ++it) {
                const Coord v = it.getCoord() - o;
                const int q = (v.x() >> 2) | ((v.y() >> 2) << 1) | ((v.z() >> 2) << 2);
                if (!out[q])
                    out[q] = new MaskLeaf(Coord(2 * o.x() + 8 * (q & 1), 2 * o.y() + 8 * (q >> 1 & 1),
                                                2 * o.z() + 8 * (q >> 2)),
                                          false);
                const Coord c = Coord(2 * (v.x() & 3), 2 * (v.y() & 3), 2 * (v.z() & 3));
                for (int dz = 0; dz < 2; ++dz)
                    for (int dy = 0; dy < 2; ++dy)
                        for (int dx = 0; dx < 2; ++dx)
                            out[q]->setValueOn(MaskLeaf::coordToOffset(c + Coord(dx, dy, dz)));
            }
            for (MaskLeaf* l : out)
                if (l) local.addLeaf(l);
        }
    });
    return mergeLocals(locals);
}

MaskTree::Ptr downsample(const MaskTree& cells) {
    auto in = voxelized(cells);
    openvdb::tree::LeafManager<const MaskTree> lm(*in);
    tbb::enumerable_thread_specific<MaskTree> locals(false);
    tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
        MaskTree& local = locals.local();
        openvdb::tree::ValueAccessor<MaskTree> acc(local);
        for (auto leaf = range.begin(); leaf; ++leaf)
            for (auto it = leaf->cbeginValueOn(); it; ++it) {
                const Coord c = it.getCoord();
                acc.setValueOn(Coord(c.x() >> 1, c.y() >> 1, c.z() >> 1));
            }
    });
    return mergeLocals(locals);
}

LevelRegions computeRegions(const GridSpec& grid, const RefinementTargets& targets, int pad) {
    LevelRegions out;
    const int N = targets.levels();
    out.levels = N;
    if (N == 0) return out;
    out.required.resize(size_t(N));
    out.split.resize(size_t(N));
    for (int L = 0; L < N; ++L) {
        // Only cells inside the grid count.
        auto t = std::make_shared<MaskTree>(*targets.split[size_t(L)]);
        const CoordBBox grid_(Coord(0), Coord(int(grid.dims[0] << L) - 1, int(grid.dims[1] << L) - 1,
                                              int(grid.dims[2] << L) - 1));
        // Criteria fill large boxes as active tiles; everything downstream (dilation with
        // IGNORE_TILES, leaf loops) works on voxels.
        if (t->hasActiveTiles()) t->voxelizeActiveTiles();
        clipToBox(*t, grid_);
        out.required[size_t(L)] = t;
    }
    out.split[size_t(N - 1)] = out.required[size_t(N - 1)];
    for (int L = N - 2; L >= 0; --L) {
        auto grown = voxelized(*out.split[size_t(L + 1)]);
        if (pad > 0)
            openvdb::tools::dilateActiveValues(*grown, pad, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                               openvdb::tools::IGNORE_TILES);
        const Coord hi(int(grid.dims[0] << (L + 1)) - 1, int(grid.dims[1] << (L + 1)) - 1,
                       int(grid.dims[2] << (L + 1)) - 1);
        clipToBox(*grown, CoordBBox(Coord(0), hi));
        auto r = std::make_shared<MaskTree>(*out.required[size_t(L)]);
        r->topologyUnion(*downsample(*grown));
        out.split[size_t(L)] = r;
    }
    return out;
}

int64_t regionsExactDepth(int N, int pad) {
    int64_t u = 0, depth = 0;  // u_L from L = N - 1 down
    for (int L = N - 2; L >= 0; --L) {
        u = (u + pad + 1) / 2;
        depth = std::max(depth, (u + (int64_t(1) << L) - 1) >> L);
    }
    return depth;
}

}  // namespace hexrefine
