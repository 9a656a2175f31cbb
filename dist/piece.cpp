#include "dist/piece.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdint>
#include <string>

#include "core/errors.h"

namespace hexrefine::dist {

namespace {

// A part's runs of ids (core/refiner.h) without the empty ones, checked to cover its n
// items once each in the order of the local index; none (a whole mesh): the identity.
// `ascending`: the global ids must ascend with the local index too.
std::vector<IdRun> coveringRuns(const std::vector<IdRun>& given, int64_t n, bool ascending, const char* item,
                                const char* items) {
    std::vector<IdRun> runs;
    for (const IdRun& r : given) {
        if (r.count < 0) throw InternalError(std::string("piece: a run of ") + items + " has a negative count");
        if (r.count > 0) runs.push_back(r);
    }
    if (runs.empty() && n) runs.push_back({0, 0, n});
    int64_t covered = 0;
    for (size_t r = 0; r < runs.size(); ++r) {
        if (runs[r].local != covered || (ascending && r > 0 && runs[r].global < runs[r - 1].global + runs[r - 1].count))
            throw InternalError(std::string("piece: the ") + item + " runs are not in the order of the rank's " + items);
        covered += runs[r].count;
    }
    if (covered != n) throw InternalError(std::string("piece: the ") + item + " runs do not cover the rank's " + items);
    return runs;
}

// From a part's arrays; with `own`, the part's node keys, hexes and scaled Jacobians are
// taken over (the hexes renumbered in place) instead of copied.
MeshPiece makePiece(const RefineOutput& part, RefineOutput* own) {
    MeshPiece p;
    p.mesh.grid = part.mesh.grid;
    p.mesh.unitShift = part.mesh.unitShift;
    p.orphanBase = part.orphanBase;
    const size_t own_ = part.mesh.nodes.size(), nh = part.mesh.hexCount(), nf = part.foreignIds.size();
    // The hexes' ids (written in full: they are not zero-filled first).
    p.hexIds.resize(nh);
    for (const IdRun& r : coveringRuns(part.hexRuns, int64_t(nh), false, "hex", "hexes"))
        for (int64_t k = 0; k < r.count; ++k) p.hexIds[size_t(r.local + k)] = r.global + k;
    // The owned nodes' ids, which ascend with the local index (core/refiner.h).
    const std::vector<IdRun> runs = coveringRuns(part.nodeRuns, int64_t(own_), true, "node", "nodes");
    // Every node, in increasing global id: the owned ones (in their order) merged with the
    // foreign ones (ascending). pos: owned local index k -> pos[k], foreign j -> pos[own_ + j].
    p.nodeIds.resize(own_ + nf);
    BigVector<uint32_t> pos(own_ + nf);
    {
        size_t i = 0, j = 0, r = 0;
        int64_t k = 0;  // within run r
        for (size_t o = 0; o < own_ + nf; ++o) {
            const int64_t mine = i < own_ ? runs[r].global + k : INT64_MAX;
            if (i < own_ && (j == nf || mine < part.foreignIds[j])) {
                p.nodeIds[o] = mine;
                pos[i++] = uint32_t(o);
                if (++k == runs[r].count) ++r, k = 0;
            } else {
                p.nodeIds[o] = part.foreignIds[j];
                pos[own_ + j++] = uint32_t(o);
            }
            if (o > 0 && p.nodeIds[o] <= p.nodeIds[o - 1])
                throw InternalError("piece: two nodes share a global id, or the foreign ids do not ascend");
        }
    }
    // Their keys in that order. Taken over, the part's own keys move up in place, from the
    // last (pos[k] >= k, and rises with k), into the room the refiner left for the foreign
    // ones: no second array of keys, whose pages would be touched anew.
    if (own && own->mesh.nodes.capacity() >= own_ + nf) {
        BigVector<Key>& keys = own->mesh.nodes;
        keys.resize(own_ + nf);
        for (size_t k = own_; k-- > 0;) keys[pos[k]] = keys[k];
        for (size_t j = 0; j < nf; ++j) keys[pos[own_ + j]] = part.foreignKeys[j];
        p.mesh.nodes = std::move(keys);
    } else {
        p.mesh.nodes.resize(own_ + nf);
        for (size_t k = 0; k < own_; ++k) p.mesh.nodes[pos[k]] = part.mesh.nodes[k];
        for (size_t j = 0; j < nf; ++j) p.mesh.nodes[pos[own_ + j]] = part.foreignKeys[j];
        if (own) release(&own->mesh.nodes);
    }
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
    BigVector<uint32_t> newId(in.mesh.nodes.size(), UINT32_MAX);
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
