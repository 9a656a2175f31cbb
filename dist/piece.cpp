#include "dist/piece.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <numeric>
#include <string>

#include "core/errors.h"

namespace hexrefine::dist {

namespace {

// From a part's arrays; with `own`, the part's node keys, hexes and scaled Jacobians are
// taken over (the hexes renumbered in place) instead of copied.
MeshPiece makePiece(const RefineOutput& part, RefineOutput* own) {
    MeshPiece p;
    p.mesh.grid = part.mesh.grid;
    p.mesh.unitShift = part.mesh.unitShift;
    p.orphanBase = part.orphanBase;
    const size_t own_ = part.mesh.nodes.size(), nh = part.mesh.hexCount(), nf = part.foreignIds.size();
    // Global ids of the owned nodes and hexes (identity for a whole mesh).
    std::vector<int64_t> ownIds(own_);
    if (part.nodeRuns.empty()) std::iota(ownIds.begin(), ownIds.end(), int64_t(0));
    for (const IdRun& r : part.nodeRuns)
        for (int64_t k = 0; k < r.count; ++k) ownIds[size_t(r.local + k)] = r.global + k;
    p.hexIds.resize(nh);
    if (part.hexRuns.empty()) std::iota(p.hexIds.begin(), p.hexIds.end(), int64_t(0));
    for (const IdRun& r : part.hexRuns)
        for (int64_t k = 0; k < r.count; ++k) p.hexIds[size_t(r.local + k)] = r.global + k;
    // Every node, in increasing global id: owned ones are i < own_, foreign ones own_ + j.
    // The owned ids are runs of consecutive ids and the foreign ones ascend: the owned
    // nodes in the order of their runs, merged with the foreign ones (no sort of nodes).
    auto idOf = [&](uint32_t i) { return i < own_ ? ownIds[i] : part.foreignIds[i - own_]; };
    std::vector<uint32_t> owned;
    owned.reserve(own_);
    if (part.nodeRuns.empty()) {
        for (size_t i = 0; i < own_; ++i) owned.push_back(uint32_t(i));
    } else {
        std::vector<IdRun> runs = part.nodeRuns;
        std::sort(runs.begin(), runs.end(), [](const IdRun& a, const IdRun& b) { return a.global < b.global; });
        for (const IdRun& r : runs)
            for (int64_t k = 0; k < r.count; ++k) owned.push_back(uint32_t(r.local + k));
        if (owned.size() != own_) throw InternalError("piece: the node runs do not cover the rank's nodes");
    }
    std::vector<uint32_t> order;
    order.reserve(own_ + nf);
    for (size_t i = 0, j = 0; i < own_ || j < nf;) {
        if (j == nf || (i < own_ && ownIds[owned[i]] < part.foreignIds[j])) order.push_back(owned[i++]);
        else order.push_back(uint32_t(own_ + j++));
    }
    owned = {};
    for (size_t i = 1; i < order.size(); ++i)
        if (idOf(order[i]) <= idOf(order[i - 1])) throw InternalError("piece: two nodes share a global id, or runs overlap");
    p.nodeIds.resize(order.size());
    p.mesh.nodes.resize(order.size());
    for (size_t i = 0; i < order.size(); ++i) {
        const uint32_t k = order[i];
        p.nodeIds[i] = idOf(k);
        p.mesh.nodes[i] = k < own_ ? part.mesh.nodes[k] : part.foreignKeys[k - own_];
    }
    // Where each node went: owned local index k -> pos[k], foreign j -> pos[own_ + j].
    std::vector<uint32_t> pos(order.size());
    for (size_t i = 0; i < order.size(); ++i) pos[order[i]] = uint32_t(i);
    order = {};
    ownIds = {};
    if (own) own->mesh.nodes = {};
    // The part's hexes index its own nodes, then its foreign ones (core/refiner.h).
    const size_t known = pos.size();
    auto local = [&](size_t h, uint32_t n) {
        if (n >= known)
            throw InternalError("piece: hex " + std::to_string(p.hexIds[h]) + " uses node index " + std::to_string(n) +
                                " of " + std::to_string(known) + " this rank holds");
        return pos[n];
    };
    if (own) {
        p.mesh.hexes = std::move(own->mesh.hexes);
        p.scaledJacobian = std::move(own->scaledJacobian);
        own->mesh.hexes = {};
        own->scaledJacobian = {};
        tbb::parallel_for(size_t(0), nh, [&](size_t h) {
            for (uint32_t& n : p.mesh.hexes[h]) n = local(h, n);
        });
    } else {
        p.mesh.hexes.resize(nh);
        tbb::parallel_for(size_t(0), nh, [&](size_t h) {
            for (int v = 0; v < 8; ++v) p.mesh.hexes[h][size_t(v)] = local(h, part.mesh.hexes[h][size_t(v)]);
        });
        p.scaledJacobian.resize(nh);
        std::copy(part.scaledJacobian.begin(), part.scaledJacobian.end(), p.scaledJacobian.begin());
    }
    p.mesh.level.resize(nh);
    p.mesh.origin.resize(nh);
    std::copy(part.mesh.level.begin(), part.mesh.level.end(), p.mesh.level.begin());
    std::copy(part.mesh.origin.begin(), part.mesh.origin.end(), p.mesh.origin.begin());
    return p;
}

}  // namespace

MeshPiece pieceOf(const RefineOutput& part) { return makePiece(part, nullptr); }

MeshPiece pieceOf(RefineOutput&& part) { return makePiece(part, &part); }

MeshPiece keptPiece(const MeshPiece& in, const std::vector<uint8_t>& keep) {
    MeshPiece p;
    p.mesh.grid = in.mesh.grid;
    p.mesh.unitShift = in.mesh.unitShift;
    p.orphanBase = in.orphanBase;
    std::vector<uint32_t> newId(in.mesh.nodes.size(), UINT32_MAX);
    size_t nh = 0;
    for (size_t h = 0; h < in.mesh.hexCount(); ++h)
        if (keep[h]) {
            ++nh;
            for (uint32_t n : in.mesh.hexes[h]) newId[n] = 0;
        }
    for (size_t n = 0; n < newId.size(); ++n)
        if (newId[n] == 0) {
            newId[n] = uint32_t(p.nodeIds.size());
            p.nodeIds.push_back(in.nodeIds[n]);
        }
    p.mesh.nodes.resize(p.nodeIds.size());
    for (size_t n = 0; n < newId.size(); ++n)
        if (newId[n] != UINT32_MAX) p.mesh.nodes[newId[n]] = in.mesh.nodes[n];
    p.mesh.hexes.resize(nh);
    p.mesh.level.resize(nh);
    p.mesh.origin.resize(nh);
    p.scaledJacobian.resize(nh);
    size_t k = 0;
    for (size_t h = 0; h < in.mesh.hexCount(); ++h) {
        if (!keep[h]) continue;
        for (int v = 0; v < 8; ++v) p.mesh.hexes[k][size_t(v)] = newId[in.mesh.hexes[h][size_t(v)]];
        p.mesh.level[k] = in.mesh.level[h];
        p.mesh.origin[k] = in.mesh.origin[h];
        p.scaledJacobian[k] = in.scaledJacobian[h];
        p.hexIds.push_back(in.hexIds[h]);
        ++k;
    }
    return p;
}

}  // namespace hexrefine::dist
