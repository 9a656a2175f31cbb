// joined_model.h: the whole FE model as rank 0 writes it into a joined file, read in
// windows from the ranks' pieces (dist/fe_piece.h) through dist/ordered_gather.h.
//
// Every rank builds it from its piece: each node comes from the rank that numbers it,
// each hex from the rank that keeps it, each set entry from the rank that holds it, all
// keyed by their place in the whole model. Rank 0 then reads the model's arrays in
// order (coordinates by node id, each block's hexes and cell fields by place, the sets
// entry by entry) while the others serve(). Rank 0 holds one window at a time; every
// rank the sets' keys (the nodes' and hexes' are the share's ids, borrowed). Collective: rank 0 calls
// finish() when its file is written.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <vector>

#include "core/comm.h"
#include "core/fe_model.h"
#include "dist/fe_piece.h"
#include "dist/ordered_gather.h"

namespace hexrefine::dist {

// A node id as it travels: 8 bytes, or 4 while the model's ids fit (wide false).
inline size_t nodeIdBytes(bool wide) { return wide ? sizeof(int64_t) : sizeof(int32_t); }
inline void putNodeId(char* out, int64_t id, bool wide) {
    if (wide) {
        std::memcpy(out, &id, sizeof id);
    } else {
        const int32_t id32 = int32_t(id);
        std::memcpy(out, &id32, sizeof id32);
    }
}
inline int64_t getNodeId(const char* in, bool wide) {
    if (wide) {
        int64_t id;
        std::memcpy(&id, in, sizeof id);
        return id;
    }
    int32_t id32;
    std::memcpy(&id32, in, sizeof id32);
    return id32;
}

// f(b0, n) for the windows [b0, b0 + n) of at most `window` items that cover [0, count).
template <typename F>
void forEachWindow(uint64_t count, uint64_t window, F f) {
    const uint64_t W = window ? window : 1;
    for (uint64_t b0 = 0; b0 < count; b0 += W) f(b0, std::min(W, count - b0));
}

class JoinedModel {
public:
    // wideIds: node ids travel in 64 bits (a model past 2^31 nodes needs it). idBase is
    // added to every node id of the connectivity where it is packed (1 for a format that
    // counts from 1), so that rank 0 writes the ids as they come.
    JoinedModel(const FePiece& piece, Comm* comm, bool wideIds, int idBase = 0);
    bool root() const { return root_; }
    void serve() { gather_.serve(); }
    void finish() { gather_.finish(); }
    int64_t peakWindowBytes() const { return gather_.peakWindowBytes(); }
    // Rank 0 of a distributed run: every dense read but the first was asked ahead (the
    // reads followed the plan).
    bool readAsPlanned() const { return gather_.fetchesAskedAhead() + 1 >= gather_.denseFetches(); }

    // The whole model's sizes, blocks (begin and count in the whole) and set sizes, on
    // every rank.
    int64_t nodes = 0, hexes = 0;
    std::vector<ElementBlock> blocks;
    std::vector<int64_t> nodeSetCounts, sideSetCounts;
    std::vector<std::array<int64_t, 6>> sideSetFaceCounts;  // per side set: its sides on each local face
    const GridSpec& grid() const { return grid_; }
    int unitShift() const { return unitShift_; }

    // Rank 0, windows [b0, b0 + n) in increasing order per array.
    // Node positions along an axis, as HexMesh::positionOf gives them.
    void nodePositions(int axis, uint64_t b0, uint64_t n, std::vector<double>& out);
    void nodePositions(int axis, uint64_t b0, uint64_t n, double* out);
    void connectivity(size_t block, uint64_t b0, uint64_t n, std::vector<int64_t>& out);  // 8 node ids (+ idBase) per hex
    // The same ids as they travel (nodeIdBytes(wide) each: int32_t, or int64_t when the
    // run is wide), straight into `out`, 8 * n of them: no copy on rank 0.
    void connectivityRaw(size_t block, uint64_t b0, uint64_t n, char* out);
    void levels(size_t block, uint64_t b0, uint64_t n, std::vector<uint8_t>& out);
    void templates(size_t block, uint64_t b0, uint64_t n, std::vector<uint8_t>& out);
    void scaledJacobians(size_t block, uint64_t b0, uint64_t n, std::vector<float>& out);
    // The next n entries of a set, in the whole model's order: node ids; (hex id, face)
    // as hex * 8 + face. Valid until the next call for that set.
    const uint64_t* nodeSet(size_t set, uint64_t n);
    const uint64_t* sideSet(size_t set, uint64_t n);
    void restartSideSet(size_t set);  // read it again from its first entry

    // Rank 0: the dense reads to come, in order, so that the others pack each next one,
    // across arrays, while rank 0 writes (OrderedGather::plan). The index is the axis or
    // the block; b0 a node, or a hex of the block, as the calls above take them.
    enum class Field { Position, Connectivity, Level, Template, ScaledJacobian };
    struct Read {
        Field field;
        size_t index;
        uint64_t b0, n;
    };
    void plan(const std::vector<Read>& reads);

private:
    std::vector<SpreadArray> arrays(const FePiece& p);
    size_t arrayOf(Field f, size_t k) const;  // the gather's array of field f of axis/block k
    const uint64_t* next(size_t array, int64_t count, uint64_t keyEnd, uint64_t n);
    template <typename T>
    void dense(size_t array, uint64_t b0, uint64_t n, std::vector<T>& out);

    GridSpec grid_;
    int unitShift_ = 0;
    bool root_ = true, wide_ = false;
    int64_t idBase_ = 0;
    size_t blockAt_ = 0, nodeSetAt_ = 0, sideSetAt_ = 0;
    OrderedGather gather_;
    std::vector<char> raw_;
    struct Pending {  // a set's entries fetched and not yet handed out
        std::vector<uint64_t> keys;
        size_t used = 0;
        uint64_t next = 0;   // the first key not fetched
        int64_t left = -1;   // entries not fetched (-1: not started)
        uint64_t window = 0;
    };
    std::vector<Pending> pending_;
};

}  // namespace hexrefine::dist
