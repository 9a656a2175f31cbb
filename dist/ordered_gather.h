// ordered_gather.h: arrays of the whole model on rank 0, window by window, in the
// serial order, from the ranks' pieces; for joined files that no rank holds whole.
//
// Each array (a coordinate, a block's connectivity, a set) is spread over the ranks:
// every rank lists the sort keys of its items (ascending, each key on one rank only) and
// packs an item's bytes when asked. Rank 0 drives: for a key range [lo, hi) it asks every
// rank at once (one broadcast), each answers with its items in the range (one gather),
// and rank 0 gets them merged in key order. A dense array (every key of the windows
// asked on some rank: nodes by id, a block's hexes by id) travels as runs of consecutive keys, a sparse
// one (a set) with every key. The other ranks serve the requests until rank
// 0 says it is done. Memory on rank 0: one window's items, whatever the mesh's size; on
// the others, the reply to one request. Collective: every rank builds the same list of
// arrays (the same count and item sizes), rank 0 calls fetch() and finish(), the others
// serve(). A plain run (no Comm) fetches from its own lists. Reading a dense array window
// after window overlaps the others' packing with rank 0's write: rank 0 asks for the next
// window as soon as it has this one's replies. The Exodus writer reads every array so;
// the others read the three coordinates in turn, which gets no look-ahead. With a plan
// (the Exodus writer's), the look-ahead runs on from one array to the next.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "core/comm.h"

namespace hexrefine::dist {

struct SpreadArray {
    using Pack = std::function<void(size_t i0, size_t i1, char* out)>;
    // The items' keys, ascending: borrowed (the piece's own ids, no copy) or held here
    // (arrays may share them).
    const uint64_t* keys = nullptr;
    size_t count = 0;
    std::shared_ptr<const std::vector<uint64_t>> hold;
    size_t itemBytes = 0;
    // Packs items [i0, i1) (of keys), itemBytes each, from `out` on; called on disjoint
    // ranges from several threads at once.
    Pack pack;

    static SpreadArray held(std::shared_ptr<const std::vector<uint64_t>> keys, size_t itemBytes, Pack pack) {
        SpreadArray s;
        s.keys = keys->data();
        s.count = keys->size();
        s.hold = std::move(keys);
        s.itemBytes = itemBytes;
        s.pack = std::move(pack);
        return s;
    }
    // Ids of the whole model (>= 0) taken as keys where they lie.
    static SpreadArray borrowed(const int64_t* ids, size_t count, size_t itemBytes, Pack pack) {
        SpreadArray s;
        s.keys = reinterpret_cast<const uint64_t*>(ids);  // the unsigned type may alias the signed
        s.count = count;
        s.itemBytes = itemBytes;
        s.pack = std::move(pack);
        return s;
    }
};

// A pack from one item's: f(i, out) for each item of the range (one indirect call per
// range, not per item).
template <typename F>
std::function<void(size_t, size_t, char*)> packEach(size_t itemBytes, F f) {
    return [itemBytes, f](size_t i0, size_t i1, char* out) {
        for (size_t i = i0; i < i1; ++i, out += itemBytes) f(i, out);
    };
}

class OrderedGather {
public:
    OrderedGather(Comm* comm, std::vector<SpreadArray> arrays);
    // Rank 0: the items of array `a` whose keys lie in [lo, hi), in key order. Ranges of
    // one array are asked in increasing order.
    void fetch(size_t a, uint64_t lo, uint64_t hi, std::vector<uint64_t>& keys, std::vector<char>& items);
    // Rank 0: the items with keys lo, lo+1, ..., hi-1, each exactly once (a dense array:
    // nodes by id, a block's hexes by id), into `items` ((hi - lo) * itemBytes bytes).
    void fetchDense(size_t a, uint64_t lo, uint64_t hi, char* items);
    // Rank 0: the dense reads to come, in order, each array's key range read in full in
    // windows of `window` keys (fetchDense). After a read's last window, the next read's
    // first is asked ahead as a window's successor is, so the others pack it while rank 0
    // writes. A fetch off the plan is served as before (and drops what was asked ahead).
    struct DenseRead {
        size_t a;
        uint64_t lo, hi;
    };
    void plan(std::vector<DenseRead> reads, uint64_t window);
    void finish();  // rank 0: releases the others
    void serve();   // the other ranks: answer until rank 0 finishes
    // The most bytes rank 0 held for one fetch (the replies and the merged window).
    int64_t peakWindowBytes() const { return peak_; }
    // Rank 0: the fetches whose window had been asked ahead (the others packed it early).
    int64_t fetchesAskedAhead() const { return askedAhead_; }
    int64_t denseFetches() const { return denseFetches_; }  // rank 0: fetchDense calls

private:
    struct Request {
        uint64_t a = 0, lo = 0, hi = 0;
        bool dense = false;
        bool operator==(const Request& o) const { return a == o.a && lo == o.lo && hi == o.hi && dense == o.dense; }
    };
    // This rank's items of the request, into b (its memory reused).
    void reply(const Request& q, Bytes& b) const;
    // Rank 0: asks every rank for q; the other ranks' replies land in recv_.
    void ask(const Request& q);
    void announce(const Request& q);
    void dropAhead();
    // The request that will follow q (by the plan, or q's next window), if known.
    bool successor(const Request& q, Request& next);
    Comm* comm_;
    std::vector<SpreadArray> arrays_;
    std::vector<uint64_t> keyEnd_;  // per array: past the largest key on any rank
    // Rank 0 announces the next window of an array read window after window once it has
    // this one's replies, so the others pack it while rank 0 writes this one. `ahead_`
    // is that request, its replies not yet taken (small ones may already wait in MPI's
    // buffers, beside the window that peakWindowBytes counts); `last_` the previous
    // dense request.
    bool hasAhead_ = false, hasLast_ = false;
    Request ahead_, last_;
    std::vector<DenseRead> plan_;
    uint64_t planWindow_ = 0;
    size_t planAt_ = 0;  // the plan's read that the last planned request was in
    int64_t peak_ = 0, askedAhead_ = 0, denseFetches_ = 0;
    // Kept from window to window, so that a window takes no new pages: the other ranks'
    // replies on rank 0 (in rank order; Comm::exchangeInto lets a buffer go once it is
    // twice its message's size, so that rank 0 does not keep one per rank at its largest
    // reply) and the reply a rank packs.
    std::vector<Bytes> recv_;
    Bytes mine_;
};

}  // namespace hexrefine::dist
