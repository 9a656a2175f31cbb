#include "dist/decomposition.h"

#include <algorithm>
#include <map>
#include <string>

#include "core/errors.h"
#include "core/limits.h"

namespace hexrefine::dist {

namespace {

// A box in block coordinates, with the weights inside it.
struct BlockBox {
    std::array<int64_t, 3> lo, hi;  // blocks [lo, hi)
};

// Base cells of the blocks [b0, b1) along axis a (the grid's last block may be partial).
int64_t cellsAlong(const std::array<int64_t, 3>& dims, int a, int64_t b0, int64_t b1) {
    return std::min(dims[size_t(a)], b1 * kBoxAlignment) - std::min(dims[size_t(a)], b0 * kBoxAlignment);
}

CellBox toCells(const std::array<int64_t, 3>& dims, const BlockBox& b) {
    CellBox c;
    for (size_t a = 0; a < 3; ++a) {
        c.lo[a] = std::min(dims[a], b.lo[a] * kBoxAlignment);
        c.hi[a] = std::min(dims[a], b.hi[a] * kBoxAlignment);
    }
    return c;
}

CellBox emptyBox() { return CellBox{}; }

// Splits box among P ranks (boxes appended in rank order); w holds the entries inside it.
void bisect(const std::array<int64_t, 3>& dims, const BlockBox& box, std::vector<BlockWeight> w, int P,
            std::vector<CellBox>& out) {
    if (P == 1) {
        out.push_back(toCells(dims, box));
        return;
    }
    // The axis with the most blocks; ties go to x, then y.
    int axis = 0;
    for (int a = 1; a < 3; ++a)
        if (box.hi[size_t(a)] - box.lo[size_t(a)] > box.hi[size_t(axis)] - box.lo[size_t(axis)]) axis = a;
    const size_t ax = size_t(axis);
    const int64_t n = box.hi[ax] - box.lo[ax];
    if (n <= 1) {  // one block: it goes to the first rank, the others own nothing
        out.push_back(toCells(dims, box));
        for (int r = 1; r < P; ++r) out.push_back(emptyBox());
        return;
    }
    // Weight of each slab of blocks across the axis: its base cells plus the extras.
    int64_t across = 1;
    for (int a = 0; a < 3; ++a)
        if (a != axis) across *= cellsAlong(dims, a, box.lo[size_t(a)], box.hi[size_t(a)]);
    std::vector<int64_t> slab(size_t(n), 0);
    for (int64_t s = 0; s < n; ++s) slab[size_t(s)] = across * cellsAlong(dims, axis, box.lo[ax] + s, box.lo[ax] + s + 1);
    for (const BlockWeight& e : w) slab[size_t(e.block[ax] - box.lo[ax])] += e.extra;
    int64_t total = 0;
    for (int64_t v : slab) total += v;
    // The cut c (blocks [lo, lo+c) left) whose sides' weight per rank differ least:
    // |left * P2 - right * P1| in exact integers; the lowest such cut wins.
    const int P1 = P / 2, P2 = P - P1;
    int64_t left = 0, bestCut = 1;
    __int128 best = -1;
    for (int64_t c = 1; c < n; ++c) {
        left += slab[size_t(c - 1)];
        const __int128 d = __int128(left) * P2 - __int128(total - left) * P1;
        const __int128 ad = d < 0 ? -d : d;
        if (best < 0 || ad < best) {
            best = ad;
            bestCut = c;
        }
    }
    BlockBox a = box, b = box;
    a.hi[ax] = box.lo[ax] + bestCut;
    b.lo[ax] = a.hi[ax];
    std::vector<BlockWeight> wa, wb;
    for (const BlockWeight& e : w) (e.block[ax] < a.hi[ax] ? wa : wb).push_back(e);
    release(&w);
    bisect(dims, a, std::move(wa), P1, out);
    bisect(dims, b, std::move(wb), P2, out);
}

void checkDims(const std::array<int64_t, 3>& dims) {
    for (int64_t d : dims)
        if (d < 1) throw InputError("a decomposition needs a grid of at least one cell along each axis");
}

}  // namespace

std::array<int64_t, 3> blockDims(const std::array<int64_t, 3>& dims) {
    std::array<int64_t, 3> b;
    for (size_t a = 0; a < 3; ++a) b[a] = (dims[a] + kBoxAlignment - 1) / kBoxAlignment;
    return b;
}

std::vector<CellBox> regularDecomposition(const std::array<int64_t, 3>& dims, const std::array<int, 3>& parts) {
    checkDims(dims);
    for (int p : parts)
        if (p < 1) throw InputError("--decomp needs at least one part along each axis");
    const std::array<int64_t, 3> nb = blockDims(dims);
    std::vector<CellBox> out;
    out.reserve(size_t(parts[0]) * size_t(parts[1]) * size_t(parts[2]));
    // Slab k of p along an axis of n blocks: blocks [k n / p, (k + 1) n / p).
    auto cut = [&](size_t a, int64_t k) { return std::min(dims[a], (k * nb[a] / parts[a]) * kBoxAlignment); };
    for (int z = 0; z < parts[2]; ++z)
        for (int y = 0; y < parts[1]; ++y)
            for (int x = 0; x < parts[0]; ++x) {
                CellBox c;
                const std::array<int64_t, 3> k{x, y, z};
                for (size_t a = 0; a < 3; ++a) {
                    c.lo[a] = cut(a, k[a]);
                    c.hi[a] = cut(a, k[a] + 1);
                }
                out.push_back(c.empty() ? emptyBox() : c);
            }
    return out;
}

std::vector<CellBox> balancedDecomposition(const std::array<int64_t, 3>& dims, std::vector<BlockWeight> weights, int P) {
    checkDims(dims);
    if (P < 1) throw InputError("a decomposition needs at least one rank");
    const std::array<int64_t, 3> nb = blockDims(dims);
    for (const BlockWeight& e : weights)
        for (size_t a = 0; a < 3; ++a)
            if (e.block[a] < 0 || e.block[a] >= nb[a])
                throw InternalError("block weight outside the grid's " + std::to_string(nb[a]) + " blocks along " +
                                    std::string(1, "xyz"[a]));
    std::vector<CellBox> out;
    out.reserve(size_t(P));
    bisect(dims, BlockBox{{0, 0, 0}, nb}, std::move(weights), P, out);
    return out;
}

std::vector<BlockWeight> blockWeights(const RefinementTargets& targets) {
    // A leaf of T_L (8^3 level-L cells) lies inside one block (8 * 2^L level-L cells wide).
    static_assert(kBoxAlignment == 8, "the shift below is log2 of the alignment");
    std::map<std::array<int64_t, 3>, int64_t> extra;  // keyed (z, y, x): block order
    for (int L = 0; L < targets.levels(); ++L)
        for (auto leaf = targets.split[size_t(L)]->cbeginLeaf(); leaf; ++leaf) {
            const openvdb::Coord o = leaf->origin();
            const int shift = L + 3;  // log2(kBoxAlignment) + L
            extra[{int64_t(o.z()) >> shift, int64_t(o.y()) >> shift, int64_t(o.x()) >> shift}] +=
                kHexesPerTargetSplit * int64_t(leaf->onVoxelCount());
        }
    std::vector<BlockWeight> out;
    out.reserve(extra.size());
    for (const auto& [zyx, w] : extra) out.push_back({{zyx[2], zyx[1], zyx[0]}, w});
    return out;
}

int64_t boxWeight(const CellBox& box, const std::vector<BlockWeight>& weights) {
    int64_t w = box.cells();
    if (box.empty()) return 0;
    for (const BlockWeight& e : weights) {
        bool in = true;
        for (size_t a = 0; a < 3; ++a) {
            const int64_t c = e.block[a] * kBoxAlignment;
            in = in && c >= box.lo[a] && c < box.hi[a];
        }
        if (in) w += e.extra;
    }
    return w;
}

}  // namespace hexrefine::dist
