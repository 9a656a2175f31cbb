#include "core/targets.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>

#include "core/regions.h"

namespace hexrefine {

RefinementTargets targetsFromBaseLevels(const Int32Tree& levelsIn) {
    auto levels = std::make_shared<Int32Tree>(levelsIn);
    if (levels->hasActiveTiles()) levels->voxelizeActiveTiles();
    int N = 0;
    for (auto it = levels->cbeginValueOn(); it; ++it) N = std::max(N, int(*it));
    RefinementTargets out;
    out.split.resize(size_t(N));
    openvdb::tree::LeafManager<const Int32Tree> lm(*levels);
    for (int L = 0; L < N; ++L) {
        // Base cells whose target is deeper than L, then their level-L descendants.
        tbb::enumerable_thread_specific<MaskTree> locals(false);
        tbb::parallel_for(lm.leafRange(), [&](const auto& range) {
            MaskTree& local = locals.local();
            for (auto leaf = range.begin(); leaf; ++leaf) {
                MaskTree::LeafNodeType* m = nullptr;
                for (auto it = leaf->cbeginValueOn(); it; ++it)
                    if (*it > L) {
                        if (!m) m = new MaskTree::LeafNodeType(leaf->origin(), false);
                        m->setValueOn(it.pos());
                    }
                if (m) local.addLeaf(m);
            }
        });
        auto t = std::make_shared<MaskTree>(false);
        for (MaskTree& l : locals) t->merge(l, openvdb::MERGE_ACTIVE_STATES);
        for (int k = 0; k < L; ++k) t = upsample(*t);
        out.split[size_t(L)] = t;
    }
    return out;
}

std::vector<std::array<int32_t, 4>> splitRecords(const RefinementTargets& targets) {
    std::vector<std::array<int32_t, 4>> out;
    for (int L = 0; L < targets.levels(); ++L) {
        MaskTree t(*targets.split[size_t(L)]);
        if (t.hasActiveTiles()) t.voxelizeActiveTiles();
        for (auto it = t.cbeginValueOn(); it; ++it) {
            const Coord c = it.getCoord();
            out.push_back({L, c.x(), c.y(), c.z()});
        }
    }
    return out;
}

Int32Tree::Ptr maxLevelPerBaseCell(const RefinementTargets& targets) {
    auto out = std::make_shared<Int32Tree>(0);
    openvdb::tree::ValueAccessor<Int32Tree> acc(*out);
    for (int L = 0; L < targets.levels(); ++L) {
        MaskTree t(*targets.split[size_t(L)]);
        if (t.hasActiveTiles()) t.voxelizeActiveTiles();
        for (auto it = t.cbeginValueOn(); it; ++it) {
            const Coord c = it.getCoord();
            const Coord base(c.x() >> L, c.y() >> L, c.z() >> L);
            if (acc.getValue(base) < L + 1) acc.setValue(base, L + 1);
        }
    }
    return out;
}

std::vector<int64_t> baseCellsPerLevel(const RefinementTargets& targets) {
    std::vector<int64_t> out(size_t(targets.levels()) + 1, 0);
    auto m = maxLevelPerBaseCell(targets);
    for (auto it = m->cbeginValueOn(); it; ++it) out[size_t(*it)] += int64_t(it.getVoxelCount());
    return out;
}

}  // namespace hexrefine
