#include "dist/ordered_gather.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstring>
#include <numeric>
#include <string>
#include <utility>

#include "core/errors.h"

namespace hexrefine::dist {

OrderedGather::OrderedGather(Comm* comm, std::vector<SpreadArray> arrays)
    : comm_(comm && comm->size() > 1 ? comm : nullptr), arrays_(std::move(arrays)) {
    std::vector<int64_t> end;
    const SpreadArray* checked = nullptr;  // arrays in a row often share their keys (a block's)
    for (const SpreadArray& a : arrays_) {
        if (!(checked && checked->keys == a.keys && checked->count == a.count) && !std::is_sorted(a.keys, a.keys + a.count))
            throw InternalError("ordered gather: a rank's keys are not ascending");
        checked = &a;
        end.push_back(a.count ? int64_t(a.keys[a.count - 1] + 1) : 0);
    }
    if (comm_) comm_->max(end);  // collective: every rank builds the same list of arrays
    keyEnd_.assign(end.begin(), end.end());
}

namespace {

// The indices [i0, i1) of this rank's items of s whose keys lie in [lo, hi).
std::pair<size_t, size_t> keyRange(const SpreadArray& s, uint64_t lo, uint64_t hi) {
    const uint64_t* k = s.keys;
    const size_t i0 = size_t(std::lower_bound(k, k + s.count, lo) - k);
    return {i0, size_t(std::lower_bound(k + i0, k + s.count, hi) - k)};
}

}  // namespace

// This rank's items of array a in [lo, hi): for a dense fetch its runs of consecutive
// keys (start, count), else every key; then the packed items.
void OrderedGather::reply(const Request& q, Bytes& b) const {
    const size_t a = size_t(q.a);
    const uint64_t lo = q.lo, hi = q.hi;
    const bool dense = q.dense;
    if (a >= arrays_.size()) throw InternalError("ordered gather: rank 0 asks for an array this rank does not have");
    const SpreadArray& s = arrays_[a];
    const uint64_t* k = s.keys;
    const std::pair<size_t, size_t> range = keyRange(s, lo, hi);
    const size_t i0 = range.first, i1 = range.second;  // plain names: lambdas capture them
    std::vector<uint64_t> head;
    if (dense) {
        for (size_t i = i0; i < i1; ++i)
            if (i == i0 || k[i] != k[i - 1] + 1) head.push_back(k[i]), head.push_back(1);
            else ++head.back();
    } else {
        head.assign(k + i0, k + i1);
    }
    const uint64_t count = head.size();
    const size_t bytes = sizeof count + head.size() * sizeof(uint64_t) + (i1 - i0) * s.itemBytes;
    sizeKept(b, bytes, false);
    char* p = b.data();
    std::memcpy(p, &count, sizeof count);
    p += sizeof count;
    if (!head.empty()) std::memcpy(p, head.data(), head.size() * sizeof(uint64_t));
    p += head.size() * sizeof(uint64_t);
    if (s.itemBytes && i1 > i0)
        tbb::parallel_for(tbb::blocked_range<size_t>(i0, i1, 8192), [&](const tbb::blocked_range<size_t>& r) {
            s.pack(r.begin(), r.end(), p + (r.begin() - i0) * s.itemBytes);
        });
}

void OrderedGather::announce(const Request& q) {
    Bytes req;
    put(req, q.a);
    put(req, q.lo);
    put(req, q.hi);
    put(req, uint8_t(q.dense));
    comm_->broadcast(std::move(req), 0);
}

// A request announced ahead and not asked after all: its replies are taken and dropped.
void OrderedGather::dropAhead() {
    if (!hasAhead_) return;
    hasAhead_ = false;
    Bytes none;
    comm_->gatherInto(none, 0, recv_);
}

void OrderedGather::ask(const Request& q) {
    if (!comm_) {  // a plain run: no other ranks' replies
        recv_.clear();
        return;
    }
    if (comm_->rank() != 0) throw InternalError("ordered gather: only rank 0 fetches");
    const bool announced = hasAhead_ && ahead_ == q;
    askedAhead_ += announced;
    if (!announced) {
        dropAhead();
        announce(q);
    }
    hasAhead_ = false;
    Bytes none;  // this rank's own items are taken from its arrays by the caller
    comm_->gatherInto(none, 0, recv_);
    // The request after this one: the others pack it while this rank writes this one.
    // Asked only now that their replies are in, so that every rank this request goes to
    // is waiting for it (a send that MPI does not buffer cannot wait on a rank that is
    // itself sending).
    Request next;
    const bool known = successor(q, next);
    hasLast_ = q.dense;
    last_ = q;
    if (known) {
        ahead_ = next;
        announce(ahead_);
        hasAhead_ = true;
    }
}

void OrderedGather::plan(std::vector<DenseRead> reads, uint64_t window) {
    plan_ = std::move(reads);
    planWindow_ = std::max<uint64_t>(window, 1);
    planAt_ = 0;
}

// By the plan: the next window of q's read, or the first of the next read. Off the plan:
// the next window of q's array when q follows the array's previous window.
bool OrderedGather::successor(const Request& q, Request& next) {
    if (!q.dense) return false;
    for (size_t i = planAt_; i < plan_.size(); ++i) {
        const DenseRead& r = plan_[i];
        if (r.a != q.a || q.lo < r.lo || q.hi > r.hi) continue;
        planAt_ = i;
        if (q.hi < r.hi) {
            next = {q.a, q.hi, std::min(r.hi, q.hi + planWindow_), true};
            return true;
        }
        for (size_t j = i + 1; j < plan_.size(); ++j)
            if (plan_[j].hi > plan_[j].lo) {
                next = {plan_[j].a, plan_[j].lo, std::min(plan_[j].hi, plan_[j].lo + planWindow_), true};
                return true;
            }
        return false;
    }
    const bool streak = hasLast_ && last_.a == q.a && last_.hi == q.lo;
    if (!streak || q.hi >= keyEnd_[size_t(q.a)]) return false;
    next = {q.a, q.hi, std::min(keyEnd_[size_t(q.a)], q.hi + (q.hi - q.lo)), true};
    return true;
}

namespace {

// A reply: its head (runs as start, count pairs; or keys) and its items.
struct Parsed {
    const uint64_t* head = nullptr;
    uint64_t count = 0;
    const char* items = nullptr;
};

Parsed parse(const Bytes& b, size_t itemBytes, bool dense) {
    Parsed r;
    if (b.size() < sizeof r.count) throw InternalError("ordered gather: a reply ends early");
    std::memcpy(&r.count, b.data(), sizeof r.count);
    if (b.size() < sizeof r.count + r.count * sizeof(uint64_t)) throw InternalError("ordered gather: a reply ends early");
    r.head = reinterpret_cast<const uint64_t*>(b.data() + sizeof r.count);  // 8-aligned: after the count
    r.items = b.data() + sizeof r.count + r.count * sizeof(uint64_t);
    uint64_t items = dense ? 0 : r.count;
    if (dense) {
        if (r.count % 2) throw InternalError("ordered gather: a reply's runs are cut");
        for (uint64_t i = 1; i < r.count; i += 2) items += r.head[i];
    }
    if (size_t(b.data() + b.size() - r.items) != items * itemBytes)
        throw InternalError("ordered gather: a reply's size is wrong");
    return r;
}

}  // namespace

void OrderedGather::fetch(size_t a, uint64_t lo, uint64_t hi, std::vector<uint64_t>& keys, std::vector<char>& items) {
    const Request q{a, lo, hi, false};
    ask(q);
    reply(q, mine_);
    const size_t w = arrays_[a].itemBytes;
    struct From {
        uint64_t key;
        const char* item;
    };
    std::vector<From> all;
    std::vector<size_t> runEnd;  // where each reply's items end in `all`
    int64_t held = 0;
    std::vector<const Bytes*> got{&mine_};
    for (const Bytes& b : recv_) got.push_back(&b);
    for (const Bytes* bp : got) {
        const Bytes& b = *bp;
        held += int64_t(b.capacity());  // kept for the next window
        const Parsed r = parse(b, w, false);
        for (uint64_t i = 0; i < r.count; ++i) {
            if (r.head[i] < lo || r.head[i] >= hi || (i && r.head[i] <= r.head[i - 1]))
                throw InternalError("ordered gather: a rank's keys are out of range or order");
            all.push_back({r.head[i], r.items + i * w});
        }
        if (r.count) runEnd.push_back(all.size());
    }
    // Each reply is in key order: merged pairwise, log2(ranks) passes (a sort of a large
    // set's windows took the bunny's joined write 0.05 s).
    auto byKey = [](const From& x, const From& y) { return x.key < y.key; };
    for (size_t width = 1; width < runEnd.size(); width *= 2)
        for (size_t i = 0; i + width < runEnd.size(); i += 2 * width) {
            const size_t begin = i ? runEnd[i - 1] : 0, mid = runEnd[i + width - 1];
            const size_t end = runEnd[std::min(i + 2 * width, runEnd.size()) - 1];
            std::inplace_merge(all.begin() + std::ptrdiff_t(begin), all.begin() + std::ptrdiff_t(mid),
                               all.begin() + std::ptrdiff_t(end), byKey);
        }
    keys.resize(all.size());
    items.resize(all.size() * w);
    for (size_t i = 0; i < all.size(); ++i) {
        if (i && all[i].key == all[i - 1].key)
            throw InternalError("ordered gather: two ranks give the item of key " + std::to_string(all[i].key));
        keys[i] = all[i].key;
        if (w) std::memcpy(items.data() + i * w, all[i].item, w);
    }
    held += int64_t(all.size() * (sizeof(From) + sizeof(uint64_t) + w));
    peak_ = std::max(peak_, held);
}

void OrderedGather::fetchDense(size_t a, uint64_t lo, uint64_t hi, char* items) {
    ++denseFetches_;
    ask({a, lo, hi, true});
    const SpreadArray& s = arrays_[a];
    const size_t w = s.itemBytes;
    // Every id of the window exactly once: the runs of every rank, sorted by their start,
    // must follow each other from lo to hi (checked on the runs, not id by id).
    struct Run {
        uint64_t start, n;
        const char* from;  // the items of a received run; null for this rank's own
        size_t i;          // this rank's own: the index of its first key
    };
    std::vector<Run> runs;
    // This rank's own items are packed where they go, run by run of consecutive ids:
    // no reply of its own to copy from.
    const uint64_t* k = s.keys;
    const std::pair<size_t, size_t> range = keyRange(s, lo, hi);
    const size_t i0 = range.first, i1 = range.second;  // plain names: lambdas capture them
    for (size_t i = i0; i < i1;) {
        size_t e = i + 1;
        while (e < i1 && k[e] == k[e - 1] + 1) ++e;
        runs.push_back({k[i], e - i, nullptr, i});
        i = e;
    }
    int64_t held = 0;
    for (const Bytes& b : recv_) {
        held += int64_t(b.capacity());  // kept for the next window
        const Parsed r = parse(b, w, true);
        const char* it = r.items;
        for (uint64_t i = 0; i < r.count; i += 2) {
            const uint64_t start = r.head[i], n = r.head[i + 1];
            if (start < lo || n > hi - start) throw InternalError("ordered gather: a rank's run lies outside the window");
            runs.push_back({start, n, it, 0});
            it += n * w;
        }
    }
    std::sort(runs.begin(), runs.end(), [](const Run& x, const Run& y) { return x.start < y.start; });
    uint64_t next = lo;
    for (const Run& r : runs) {
        if (r.start != next)
            throw InternalError(r.start < next ? "ordered gather: the item of id " + std::to_string(r.start) + " comes twice"
                                               : "ordered gather: no rank gives the items of ids " + std::to_string(next) +
                                                     " to " + std::to_string(r.start - 1));
        next += r.n;
    }
    if (next != hi)
        throw InternalError("ordered gather: no rank gives the items of ids " + std::to_string(next) + " to " +
                            std::to_string(hi - 1));
    // Copied and packed in parallel, long runs in parts.
    std::vector<Run> parts;
    constexpr uint64_t kPart = 8192;
    for (const Run& r : runs)
        for (uint64_t at = 0; at < r.n; at += kPart)
            parts.push_back({r.start + at, std::min(kPart, r.n - at), r.from ? r.from + at * w : nullptr, r.i + at});
    if (w)
        tbb::parallel_for(tbb::blocked_range<size_t>(0, parts.size(), 1), [&](const tbb::blocked_range<size_t>& rg) {
            for (size_t j = rg.begin(); j < rg.end(); ++j) {
                const Run& r = parts[j];
                char* to = items + (r.start - lo) * w;
                if (r.from) std::memcpy(to, r.from, r.n * w);
                else s.pack(r.i, r.i + r.n, to);
            }
        });
    peak_ = std::max(peak_, held + int64_t(hi - lo) * int64_t(w) + int64_t((runs.size() + parts.size()) * sizeof(Run)));
}

void OrderedGather::finish() {
    if (!comm_) return;
    dropAhead();
    comm_->broadcast({}, 0);
}

void OrderedGather::serve() {
    if (!comm_) return;
    for (;;) {
        const Bytes req = comm_->broadcast({}, 0);
        if (req.empty()) return;
        Reader rd(req);
        Request q;
        q.a = rd.get<uint64_t>();
        q.lo = rd.get<uint64_t>();
        q.hi = rd.get<uint64_t>();
        q.dense = rd.get<uint8_t>() != 0;
        reply(q, mine_);
        comm_->gatherInto(mine_, 0, recv_);
    }
}

}  // namespace hexrefine::dist
