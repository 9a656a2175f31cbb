#include "core/fe_model.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <atomic>

#include <algorithm>
#include <utility>

#include "core/big_vector.h"
#include "core/parallel_arrays.h"
#include "core/errors.h"
#include "core/hex_topology.h"

namespace hexrefine {

const char* keepName(Keep k) {
    switch (k) {
        case Keep::All: return "all";
        case Keep::Inside: return "inside";
        case Keep::Outside: return "outside";
    }
    return "?";
}

namespace {

constexpr size_t kChunk = size_t(1) << 15;

// Indices i in [0, n) with pick(i) >= 0, grouped by pick(i) (stable within a group),
// computed in parallel chunks. Returns the group starts (size groups + 1).
template <typename Pick, typename Out>
std::vector<uint64_t> stableGroups(size_t n, int groups, Pick pick, Out& out) {
    const size_t chunks = (n + kChunk - 1) / kChunk;
    std::vector<uint64_t> count(chunks * size_t(groups), 0);
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        for (size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
            const int g = pick(i);
            if (g >= 0) ++count[c * size_t(groups) + size_t(g)];
        }
    });
    std::vector<uint64_t> start(size_t(groups) + 1, 0), at(chunks * size_t(groups));
    uint64_t running = 0;
    for (int g = 0; g < groups; ++g) {
        start[size_t(g)] = running;
        for (size_t c = 0; c < chunks; ++c) {
            at[c * size_t(groups) + size_t(g)] = running;
            running += count[c * size_t(groups) + size_t(g)];
        }
    }
    start[size_t(groups)] = running;
    out.resize(running);
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        for (size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
            const int g = pick(i);
            if (g >= 0) out[at[c * size_t(groups) + size_t(g)]++] = uint32_t(i);
        }
    });
    return start;
}

// Per mask k, the indices i in [0, n) with bits(i) & masks[k], ascending, into *outs[k]:
// one pass counts and one fills for every mask (a node is in several node sets; a pass
// per set took a quarter of a rank's model).
template <typename Bits>
void stableMembers(size_t n, const std::vector<uint8_t>& masks, Bits bits, const std::vector<std::vector<uint32_t>*>& outs) {
    const size_t chunks = (n + kChunk - 1) / kChunk, K = masks.size();
    std::vector<uint64_t> at(chunks * K, 0);
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        for (size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i)
            if (const uint8_t b = bits(i))
                for (size_t k = 0; k < K; ++k) at[c * K + k] += (b & masks[k]) != 0;
    });
    for (size_t k = 0; k < K; ++k) {
        uint64_t running = 0;
        for (size_t c = 0; c < chunks; ++c) running += std::exchange(at[c * K + k], running);
        outs[k]->resize(running);
    }
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        for (size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i)
            if (const uint8_t b = bits(i))
                for (size_t k = 0; k < K; ++k)
                    if (b & masks[k]) (*outs[k])[at[c * K + k]++] = uint32_t(i);
    });
}

// Per-node flags, set by plain (relaxed) stores from many threads: no read-modify-write.
using Flags = AtomicArray<uint8_t>;

Flags zeroFlags(size_t n) { return atomicsFilled<uint8_t>(n, 0); }

}  // namespace

namespace {

// The refined mesh's arrays, with their owners when the caller gave them up: then each is
// freed as soon as the model no longer reads it, so the model's arrays reuse that memory
// rather than adding to it.
struct Refined {
    const HexMesh& in;
    const BigVector<float>& sj;
    HexMesh* own = nullptr;
    BigVector<float>* ownSj = nullptr;
};

FeModel build(Refined r, const std::vector<uint8_t>& inside, Keep keep, BlockMode mode, FePieceContext* piece) {
    const HexMesh& in = r.in;
    const size_t nh = in.hexes.size(), nn = in.nodes.size();
    if (keep != Keep::All && inside.size() != nh)
        throw InputError(std::string("--keep ") + keepName(keep) + " needs a level set to tell inside from outside");
    if (mode == BlockMode::Region && inside.size() != nh)
        throw InputError("--blocks region needs a level set to tell inside from outside");

    // Block of each hex; -1 drops it.
    int maxLevel = 0;
    for (uint8_t L : in.level) maxLevel = std::max(maxLevel, int(L));
    const int nBlocks = piece ? int(piece->blocks.size()) : mode == BlockMode::Level ? maxLevel + 1 : 2;
    if (piece && mode == BlockMode::Level && maxLevel >= nBlocks)
        throw InternalError("a rank's piece has a level the whole model's blocks do not");
    auto blockOf = [&](size_t h) -> int {
        const bool in_ = !inside.empty() && inside[h];
        if (keep != Keep::All && (keep == Keep::Inside) != in_) return -1;
        return mode == BlockMode::Level ? int(in.level[h]) : (in_ ? 0 : 1);
    };
    // Every hex kept, already grouped by block (--keep all with blocks by level: the
    // refined mesh lists its hexes level by level): model hex i is hex i, no order is
    // made, and an owned mesh's hex arrays are taken over below instead of copied.
    const bool inOrder = keep == Keep::All && mode == BlockMode::Level && std::is_sorted(in.level.begin(), in.level.end());
    BigVector<uint32_t> order;  // otherwise kept hexes by block: new hex i is old hex order[i]
    std::vector<uint64_t> start(size_t(nBlocks) + 1, 0);
    if (inOrder) {
        for (uint8_t L : in.level) ++start[size_t(L) + 1];
        for (int b = 0; b < nBlocks; ++b) start[size_t(b) + 1] += start[size_t(b)];
    } else {
        start = stableGroups(nh, nBlocks, blockOf, order);
    }
    const uint64_t kept = inOrder ? nh : order.size();
    auto hexAt = [&](size_t i) { return inOrder ? uint32_t(i) : order[i]; };
    if (kept == 0 && !piece)
        throw InputError(std::string("--keep ") + keepName(keep) + " keeps no hex: the object is not in the grid "
                         "(check --origin/--dims, or the level set's sign)");

    FeModel m;
    m.mesh.grid = in.grid;
    m.mesh.unitShift = in.unitShift;
    for (int b = 0; b < nBlocks; ++b) {
        ElementBlock eb;
        eb.id = b + 1;
        eb.name = mode == BlockMode::Level ? "level_" + std::to_string(b) : (b == 0 ? "inside" : "outside");
        eb.begin = start[size_t(b)];
        eb.count = start[size_t(b) + 1] - start[size_t(b)];
        if (piece ? piece->blocks[size_t(b)] != 0 : eb.count != 0) m.blocks.push_back(eb);
    }

    // Side sets, in new hex numbering (new hex i is old hex order[i]). The refined mesh
    // is conformal, so a face of a kept hex bounds the kept region iff it lies on the
    // domain box or its partner hex was dropped. Only the thin frontier between kept and
    // dropped hexes needs looking at.
    const BigVector<uint8_t>* given = piece ? piece->used : nullptr;
    if (given && given->size() != nn) throw InternalError("a rank's used nodes are not its mesh's");
    Flags used = zeroFlags(given ? 0 : nn);
    if (!given)
        tbb::parallel_for(size_t(0), size_t(kept), [&](size_t i) {
            for (uint32_t n : in.hexes[hexAt(i)]) used[n].store(1, std::memory_order_relaxed);
        });
    auto isUsed = [&](size_t n) { return given ? (*given)[n] != 0 : used[n].load(std::memory_order_relaxed) != 0; };
    const char* faceNames[6] = {"xmin", "xmax", "ymin", "ymax", "zmin", "zmax"};
    std::vector<SideSet> sides(8);
    for (int i = 0; i < 6; ++i) sides[size_t(i)].name = faceNames[i];
    sides[6].name = "surface";
    sides[7].name = "boundary";
    {
        std::array<int64_t, 3> extent;
        for (int a = 0; a < 3; ++a) extent[size_t(a)] = in.grid.dims[size_t(a)] << in.unitShift;
        enum : uint8_t { kDropped = 1, kKept = 2, kBox = 4 };
        // With no hex dropped there is no frontier: no dropped flags, no dropped faces.
        const bool anyDropped = kept < nh;
        // One pass over the dropped hexes marks their nodes and lists, by their sorted
        // nodes, their faces whose four nodes kept hexes use too (few: the frontier). A
        // kept hex's face bounds the kept region iff its partner is dropped, that is (the
        // mesh is conformal) iff a dropped hex has a face of the same four nodes. (A map
        // from each frontier node to its dropped hexes took three arrays the size of the
        // nodes, 36 MB of new pages for the bunny, and a rank a third of its model's time.)
        using Quad4 = std::array<uint32_t, 4>;
        auto sortedQuad = [&](const std::array<uint32_t, 8>& c, int f) {
            Quad4 q;
            for (int k = 0; k < 4; ++k) q[size_t(k)] = c[size_t(kFace[f][k])];
            std::sort(q.begin(), q.end());
            return q;
        };
        Flags dropped = zeroFlags(anyDropped ? nn : 0);
        std::vector<Quad4> droppedFaces;
        if (anyDropped) {
            tbb::enumerable_thread_specific<std::vector<Quad4>> local;
            tbb::parallel_for(tbb::blocked_range<size_t>(0, nh, 4096), [&](const auto& rg) {
                auto& out = local.local();
                for (size_t h = rg.begin(); h != rg.end(); ++h) {
                    if (blockOf(h) >= 0) continue;
                    const auto& c = in.hexes[h];
                    bool near = false;
                    for (uint32_t n : c) {
                        dropped[n].store(1, std::memory_order_relaxed);
                        near = near || isUsed(n);
                    }
                    if (!near) continue;
                    for (int f = 0; f < 6; ++f) {
                        bool all = true;
                        for (int k = 0; k < 4 && all; ++k) all = isUsed(c[size_t(kFace[f][k])]);
                        if (all) out.push_back(sortedQuad(c, f));
                    }
                }
            });
            for (const auto& v : local) droppedFaces.insert(droppedFaces.end(), v.begin(), v.end());
            tbb::parallel_sort(droppedFaces.begin(), droppedFaces.end());
        }
        BigVector<uint8_t> flag(nn);
        tbb::parallel_for(size_t(0), nn, [&](size_t n) {
            uint8_t f = (isUsed(n) ? kKept : 0) |
                        (anyDropped && dropped[n].load(std::memory_order_relaxed) ? kDropped : 0);
            for (int a = 0; a < 3; ++a) f |= (in.nodes[n][a] == 0 || in.nodes[n][a] == extent[size_t(a)]) ? kBox : 0;
            flag[n] = f;
        });
        release(&dropped);
        tbb::enumerable_thread_specific<std::array<std::vector<std::pair<uint32_t, uint8_t>>, 7>> found;
        tbb::parallel_for(tbb::blocked_range<size_t>(0, size_t(kept), 4096), [&](const auto& rg) {
            auto& out = found.local();
            for (size_t i = rg.begin(); i != rg.end(); ++i) {
                const auto& c = in.hexes[hexAt(i)];
                // Most hexes touch neither the box nor a dropped hex: 8 flags, not 24.
                uint8_t any = 0;
                for (uint32_t n : c) any |= flag[n];
                if (!(any & (kBox | kDropped))) continue;
                for (int f = 0; f < 6; ++f) {
                    uint32_t q[4];
                    uint8_t all = 0xFF;
                    for (int k = 0; k < 4; ++k) {
                        q[k] = c[size_t(kFace[f][k])];
                        all &= flag[q[k]];
                    }
                    if (all & kBox) {
                        int plane = -1;
                        for (int a = 0; a < 3 && plane < 0; ++a)
                            for (int s = 0; s < 2 && plane < 0; ++s) {
                                const int64_t v = s ? extent[size_t(a)] : 0;
                                bool on = true;
                                for (int k = 0; k < 4; ++k) on = on && in.nodes[q[k]][a] == v;
                                if (on) plane = 2 * a + s;
                            }
                        if (plane >= 0) {
                            out[size_t(plane)].push_back({uint32_t(i), uint8_t(f)});
                            continue;
                        }
                    }
                    if (!(all & kDropped)) continue;
                    if (std::binary_search(droppedFaces.begin(), droppedFaces.end(), sortedQuad(c, f)))
                        out[6].push_back({uint32_t(i), uint8_t(f)});
                }
            }
        });
        for (auto& arr : found)
            for (int k = 0; k < 7; ++k)
                sides[size_t(k)].sides.insert(sides[size_t(k)].sides.end(), arr[size_t(k)].begin(), arr[size_t(k)].end());
    }
    if (piece)  // the kept faces whose partner across the cut is dropped, in model numbering
        for (const auto& [hex, f] : piece->cutSurface) {
            const uint32_t h = hex;
            const int b = blockOf(h);
            if (b < 0) throw InternalError("a cut face of the kept surface belongs to a dropped hex");
            if (inOrder) {
                sides[6].sides.emplace_back(h, f);
                continue;
            }
            const uint32_t* lo = order.data() + start[size_t(b)];
            const uint32_t* at = std::lower_bound(lo, static_cast<const uint32_t*>(order.data() + start[size_t(b) + 1]), h);
            sides[6].sides.emplace_back(uint32_t(at - order.data()), f);
        }
    for (int k = 0; k < 7; ++k) {
        tbb::parallel_sort(sides[size_t(k)].sides.begin(), sides[size_t(k)].sides.end());
        sides[7].sides.insert(sides[7].sides.end(), sides[size_t(k)].sides.begin(), sides[size_t(k)].sides.end());
    }
    tbb::parallel_sort(sides[7].sides.begin(), sides[7].sides.end());

    // The kept hexes' cell fields, then their nodes renumbered in their original order,
    // then the hexes: each refined array given up is freed once copied, or taken over
    // where nothing moves (no new memory touched: on a VM whose host takes freed pages
    // back, a new page costs more than the copy).
    const bool takeOver = inOrder && r.own && r.ownSj;
    if (takeOver) {
        m.mesh.level = std::move(r.own->level);
        m.mesh.origin = std::move(r.own->origin);
        m.scaledJacobian = std::move(*r.ownSj);
    } else {
        m.mesh.level.resize(kept);
        m.mesh.origin.resize(kept);
        m.scaledJacobian.resize(kept);
        tbb::parallel_for(size_t(0), size_t(kept), [&](size_t i) {
            const uint32_t h = hexAt(i);
            m.mesh.level[i] = in.level[h];
            m.mesh.origin[i] = in.origin[h];
            m.scaledJacobian[i] = r.sj[h];
        });
        if (r.own) release(&r.own->level), release(&r.own->origin);
        release(r.ownSj);
    }
    BigVector<uint32_t> keptNodes;
    stableGroups(nn, 1, [&](size_t n) { return isUsed(n) ? 0 : -1; }, keptNodes);
    release(&used);
    const bool allNodes = keptNodes.size() == nn;  // then node i of the model is node i
    // Nodes before the first dropped one keep their numbers (keptNodes ascends): only
    // those after it are renumbered. A rank's piece drops few, mostly orphans, which come
    // last (core/refiner.h), so its hexes are read through but hardly written.
    size_t first = 0;
    {
        size_t lo = 0, hi = keptNodes.size();  // the first i with keptNodes[i] != i
        while (lo < hi) {
            const size_t mid = lo + (hi - lo) / 2;
            if (keptNodes[mid] == mid) lo = mid + 1;
            else hi = mid;
        }
        first = lo;
    }
    BigVector<uint32_t> renumber(allNodes ? 0 : nn - first);  // node first + j -> renumber[j], for kept ones
    tbb::parallel_for(first, allNodes ? first : keptNodes.size(),
                      [&](size_t i) { renumber[keptNodes[i] - first] = uint32_t(i); });
    auto newIndex = [&](uint32_t n) { return n < first ? n : renumber[n - first]; };
    if (takeOver) {
        // Kept nodes moved down in place (keptNodes ascends, so node keptNodes[i] >= i is
        // read before anything is written over it; in order, hence one thread).
        BigVector<Key>& nodes = r.own->nodes;
        if (!allNodes)
            for (size_t i = first; i < keptNodes.size(); ++i) nodes[i] = nodes[keptNodes[i]];
        nodes.resize(keptNodes.size());
        m.mesh.nodes = std::move(nodes);
    } else {
        m.mesh.nodes.resize(keptNodes.size());
        tbb::parallel_for(size_t(0), keptNodes.size(), [&](size_t i) { m.mesh.nodes[i] = in.nodes[keptNodes[i]]; });
        if (r.own) release(&r.own->nodes);
    }
    if (piece) piece->nodeOrder = std::move(keptNodes);
    release(&keptNodes);
    if (takeOver) {
        BigVector<std::array<uint32_t, 8>>& hexes = r.own->hexes;
        if (!allNodes)
            tbb::parallel_for(size_t(0), size_t(kept), [&](size_t h) {
                for (uint32_t& n : hexes[h])
                    if (n >= first) n = newIndex(n);  // written only where it changes
            });
        m.mesh.hexes = std::move(hexes);
    } else {
        m.mesh.hexes.resize(kept);
        tbb::parallel_for(size_t(0), size_t(kept), [&](size_t i) {
            const uint32_t h = hexAt(i);
            for (int v = 0; v < 8; ++v)
                m.mesh.hexes[i][size_t(v)] = allNodes ? in.hexes[h][size_t(v)] : newIndex(in.hexes[h][size_t(v)]);
        });
        if (r.own) release(&r.own->hexes);
    }
    release(&renumber);
    if (piece) piece->sameHexes = inOrder;
    if (piece && !inOrder) piece->hexOrder = std::move(order);
    release(&order);

    // Node sets: each kept node carries one bit per set it belongs to.
    Flags member = zeroFlags(m.mesh.nodes.size());
    for (size_t k = 0; k < 7; ++k)
        tbb::parallel_for(size_t(0), sides[k].sides.size(), [&](size_t i) {
            const auto& [h, f] = sides[k].sides[i];
            for (int v = 0; v < 4; ++v)
                member[m.mesh.hexes[h][size_t(kFace[f][v])]].fetch_or(uint8_t(1u << k), std::memory_order_relaxed);
        });
    std::vector<uint8_t> masks;
    m.nodeSets.resize(sides.size());
    std::vector<std::vector<uint32_t>*> outs;
    for (size_t i = 0; i < sides.size(); ++i) {
        sides[i].id = int(i) + 1;
        m.nodeSets[i].id = sides[i].id;
        m.nodeSets[i].name = sides[i].name;
        masks.push_back(i == 7 ? uint8_t(0x7F) : uint8_t(1u << i));  // "boundary": any of them
        outs.push_back(&m.nodeSets[i].nodes);
    }
    stableMembers(member.size(), masks, [&](size_t n) { return member[n].load(std::memory_order_relaxed); }, outs);
    m.sideSets = std::move(sides);
    return m;
}

}  // namespace

FeModel buildFeModel(const HexMesh& in, const BigVector<float>& sj, const std::vector<uint8_t>& inside, Keep keep,
                     BlockMode mode) {
    return build({in, sj}, inside, keep, mode, nullptr);
}

FeModel buildFeModelPiece(const HexMesh& in, const BigVector<float>& sj, const std::vector<uint8_t>& inside, Keep keep,
                          BlockMode mode, FePieceContext& piece) {
    return build({in, sj}, inside, keep, mode, &piece);
}

FeModel buildFeModelPiece(HexMesh&& in, BigVector<float>&& sj, const std::vector<uint8_t>& inside, Keep keep,
                          BlockMode mode, FePieceContext& piece) {
    FeModel m = build({in, sj, &in, &sj}, inside, keep, mode, &piece);
    in = HexMesh{};
    return m;
}

NonManifoldEdges nonManifoldEdges(const FeModel& m) {
    NonManifoldEdges out;
    const SideSet* boundary = nullptr;
    for (const SideSet& s : m.sideSets)
        if (s.name == "boundary") boundary = &s;
    if (!boundary || boundary->sides.empty()) return out;
    // Each boundary face's four edges as (low node, high node); a manifold edge is seen
    // twice, one where two kept hexes touch along it only four times.
    const auto& sides = boundary->sides;
    std::vector<uint64_t> edges(sides.size() * 4);
    tbb::parallel_for(size_t(0), sides.size(), [&](size_t i) {
        const auto& hex = m.mesh.hexes[sides[i].first];
        const int* f = kFace[sides[i].second];
        for (int k = 0; k < 4; ++k) {
            const uint64_t a = hex[size_t(f[k])], b = hex[size_t(f[(k + 1) % 4])];
            edges[i * 4 + size_t(k)] = std::min(a, b) << 32 | std::max(a, b);
        }
    });
    tbb::parallel_sort(edges.begin(), edges.end());
    for (size_t i = 0; i < edges.size();) {
        size_t j = i;
        while (j < edges.size() && edges[j] == edges[i]) ++j;
        if (j - i > 2) {
            if (out.count++ == 0) out.where[0] = uint32_t(edges[i] >> 32), out.where[1] = uint32_t(edges[i]);
        }
        i = j;
    }
    return out;
}

FeModel buildFeModel(HexMesh&& in, BigVector<float>&& sj, const std::vector<uint8_t>& inside, Keep keep,
                     BlockMode mode) {
    FeModel m = build({in, sj, &in, &sj}, inside, keep, mode, nullptr);
    in = HexMesh{};  // what was left of it (the grid)
    return m;
}

}  // namespace hexrefine
