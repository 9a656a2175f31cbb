// The ordered gather (dist/ordered_gather.h) brings rank 0 every array's items in key
// order, whatever the order rank 0 asks in: on random arrays spread over 2 to 5 thread
// "ranks" (dense ones, each key on one random rank, and sparse ones), rank 0 reads them in
// random windows, mostly one array window after window in windows of one length (the
// next window is then asked for ahead and asked next), sometimes another length or a
// jump to another array or back (a window asked ahead is then dropped), and stops at a
// random point (with a window still asked ahead). Every window
// must be the items that the serial arrays hold there.
#include <gtest/gtest.h>

#include <cstring>
#include <mutex>
#include <random>

#include "core/errors.h"
#include "dist/ordered_gather.h"
#include "dist/thread_comm.h"

using namespace hexrefine;
using namespace hexrefine::dist;

namespace {

struct Whole {
    // Per array: every key (ascending), its item (itemBytes each), the rank holding it.
    std::vector<std::vector<uint64_t>> keys;
    std::vector<std::vector<char>> items;
    std::vector<std::vector<int>> rankOf;
    std::vector<size_t> itemBytes;
    std::vector<bool> dense;
};

Whole randomWhole(std::mt19937& rng, int P) {
    Whole w;
    const int arrays = 1 + int(rng() % 5);
    for (int a = 0; a < arrays; ++a) {
        const bool dense = rng() % 3 != 0;
        const size_t n = rng() % 4 == 0 ? 0 : rng() % 3000;
        const size_t bytes = dense ? 1 + rng() % 12 : rng() % 2 * (1 + rng() % 8);
        std::vector<uint64_t> k;
        uint64_t next = 0;
        for (size_t i = 0; i < n; ++i) k.push_back(dense ? next++ : (next += 1 + rng() % 9));
        std::vector<char> items(n * bytes);
        for (char& c : items) c = char(rng());
        std::vector<int> rank(n);
        // Runs of one rank, as a decomposition gives, with some single items between.
        for (size_t i = 0; i < n; ++i) rank[i] = (i && rng() % 8) ? rank[i - 1] : int(rng() % unsigned(P));
        w.keys.push_back(std::move(k));
        w.items.push_back(std::move(items));
        w.rankOf.push_back(std::move(rank));
        w.itemBytes.push_back(bytes);
        w.dense.push_back(dense);
    }
    return w;
}

// Rank `rank`'s part of each array of w, as SpreadArrays over its items (kept in `items`).
std::vector<SpreadArray> rankArrays(const Whole& w, int rank, std::vector<std::vector<char>>& items) {
    items.assign(w.keys.size(), {});
    std::vector<SpreadArray> arrays;
    for (size_t a = 0; a < w.keys.size(); ++a) {
        auto k = std::make_shared<std::vector<uint64_t>>();
        for (size_t i = 0; i < w.keys[a].size(); ++i)
            if (w.rankOf[a][i] == rank) {
                k->push_back(w.keys[a][i]);
                items[a].insert(items[a].end(), w.items[a].begin() + std::ptrdiff_t(i * w.itemBytes[a]),
                                w.items[a].begin() + std::ptrdiff_t((i + 1) * w.itemBytes[a]));
            }
        const size_t b = w.itemBytes[a];
        const std::vector<char>* mine = &items[a];
        arrays.push_back(SpreadArray::held(k, b, [mine, b](size_t i0, size_t i1, char* out) {
            if (b) std::memcpy(out, mine->data() + i0 * b, (i1 - i0) * b);
        }));
    }
    return arrays;
}

// Rank 0: whether the window [lo, hi) of array a, fetched as its kind is (fetchDense or
// fetch), holds the serial array's keys and items there.
bool windowIsSerial(OrderedGather& g, const Whole& w, size_t a, uint64_t lo, uint64_t hi) {
    std::vector<uint64_t> gotKeys, wantKeys;
    std::vector<char> got, want;
    if (w.dense[a]) {
        got.resize((hi - lo) * w.itemBytes[a]);
        g.fetchDense(a, lo, hi, got.data());
        for (uint64_t k = lo; k < hi; ++k) gotKeys.push_back(k);
    } else {
        g.fetch(a, lo, hi, gotKeys, got);
    }
    for (size_t i = 0; i < w.keys[a].size(); ++i)
        if (w.keys[a][i] >= lo && w.keys[a][i] < hi) {
            wantKeys.push_back(w.keys[a][i]);
            want.insert(want.end(), w.items[a].begin() + std::ptrdiff_t(i * w.itemBytes[a]),
                        w.items[a].begin() + std::ptrdiff_t((i + 1) * w.itemBytes[a]));
        }
    return gotKeys == wantKeys && got == want;
}

}  // namespace

TEST(OrderedGather, RankZeroGetsTheSerialItemsWhateverItAsksAndInWhatOrder) {
    int64_t windows = 0;
    for (uint32_t seed = 1; seed <= 60; ++seed) {
        std::mt19937 rng(seed);
        const int P = 2 + int(rng() % 4);
        const Whole w = randomWhole(rng, P);
        const uint32_t plan = uint32_t(rng());
        std::mutex m;
        int64_t failures = 0;
        runRanks(P, [&](Comm& comm) {
            std::vector<std::vector<char>> items;  // this rank's part of each array
            OrderedGather g(&comm, rankArrays(w, comm.rank(), items));
            if (comm.rank() != 0) {
                g.serve();
                return;
            }
            std::mt19937 r(plan);
            std::vector<uint64_t> at(w.keys.size(), 0);  // a sparse array's next key
            // Each array mostly read in windows of one length, as the writers read: the
            // window asked ahead is then the one asked next.
            std::vector<uint64_t> len(w.keys.size());
            for (uint64_t& l : len) l = 1 + r() % 300;
            int64_t mine = 0, bad = 0;
            const int steps = int(r() % 60);
            size_t a = 0;
            for (int s = 0; s < steps; ++s) {
                if (s == 0 || r() % 4 == 0) a = r() % w.keys.size();  // runs of one array
                const uint64_t end = w.keys[a].empty() ? 0 : w.keys[a].back() + 1;
                // Mostly window after window; now and then a jump (dense arrays only: a
                // sparse one is asked in increasing ranges).
                uint64_t lo = at[a];
                if (w.dense[a] && r() % 4 == 0) lo = end ? r() % end : 0;
                const uint64_t hi = std::min<uint64_t>(end, lo + (r() % 5 ? len[a] : 1 + r() % 700));
                if (lo >= hi) continue;
                bad += !windowIsSerial(g, w, a, lo, hi);
                ++mine;
                at[a] = hi;
            }
            g.finish();
            std::lock_guard<std::mutex> lock(m);
            windows += mine;
            failures += bad;
        });
        EXPECT_EQ(failures, 0) << "seed " << seed;
        if (::testing::Test::HasFailure()) return;
    }
    EXPECT_GT(windows, 600);  // the plans asked for something
}

// A dense array must bring each id of a window exactly once: an id two ranks both give,
// or ids no rank gives, are an internal error on rank 0 (named), not a window of stale
// or doubled items. Rank 0 then releases the others as usual.
TEST(OrderedGather, ADenseWindowWithAnIdTwiceOrMissingIsAnInternalError) {
    struct Case {
        std::vector<uint64_t> keys0, keys1;
        uint64_t hi;
        const char* says;
    };
    const std::vector<Case> cases = {
        {{0, 1, 2, 3}, {3, 4, 5}, 6, "item of id 3 comes twice"},
        {{0, 1}, {3}, 4, "no rank gives the items of ids 2 to 2"},
        {{0, 1}, {2}, 4, "no rank gives the items of ids 3 to 3"},
        {{0, 1, 1}, {2}, 3, "item of id 1 comes twice"},
    };
    for (const Case& c : cases) {
        std::string message;
        runRanks(2, [&](Comm& comm) {
            auto k = std::make_shared<std::vector<uint64_t>>(comm.rank() == 0 ? c.keys0 : c.keys1);
            std::vector<SpreadArray> arrays;
            arrays.push_back(SpreadArray::held(k, 4, [](size_t i0, size_t i1, char* out) {
                std::memset(out, 7, (i1 - i0) * 4);
            }));
            OrderedGather g(&comm, std::move(arrays));
            if (comm.rank() != 0) {
                g.serve();
                return;
            }
            std::vector<char> got(c.hi * 4);
            try {
                g.fetchDense(0, 0, c.hi, got.data());
            } catch (const InternalError& e) {
                message = e.what();
            }
            g.finish();
        });
        EXPECT_NE(message.find(c.says), std::string::npos) << "got: \"" << message << "\", want: " << c.says;
    }
}

// With a plan (the Exodus writer's: dense arrays each read in full, window after
// window, one array after another), every window after the first was asked ahead, the
// first window of each next array included; a fetch off the plan (another window
// length, a sparse array, an array read again) still brings the serial items, and the
// plan's look-ahead resumes after it.
TEST(OrderedGather, APlanAsksEveryNextWindowAheadAcrossArrays) {
    for (uint32_t seed = 1; seed <= 30; ++seed) {
        std::mt19937 rng(seed);
        const int P = 2 + int(rng() % 3);
        Whole w = randomWhole(rng, P);
        // Four more random sets of arrays, so that a plan most often crosses several
        // arrays and a sparse one is there to read off it.
        for (int extra = 0; extra < 4; ++extra) {
            Whole x = randomWhole(rng, P);
            for (size_t a = 0; a < x.keys.size(); ++a) {
                w.keys.push_back(x.keys[a]);
                w.items.push_back(x.items[a]);
                w.rankOf.push_back(x.rankOf[a]);
                w.itemBytes.push_back(x.itemBytes[a]);
                w.dense.push_back(x.dense[a]);
            }
        }
        const bool offPlan = seed % 2 == 0;
        std::mutex m;
        int64_t failures = 0, ahead = 0, planned = 0, firstOfPlan = 0;
        runRanks(P, [&](Comm& comm) {
            std::vector<std::vector<char>> items;
            OrderedGather g(&comm, rankArrays(w, comm.rank(), items));
            if (comm.rank() != 0) {
                g.serve();
                return;
            }
            std::mt19937 r(seed * 7919u);
            const uint64_t W = 1 + r() % 400;
            std::vector<OrderedGather::DenseRead> plan;
            for (size_t a = 0; a < w.keys.size(); ++a)
                if (w.dense[a] && !w.keys[a].empty() && r() % 4) plan.push_back({a, 0, w.keys[a].back() + 1});
            std::shuffle(plan.begin(), plan.end(), r);
            g.plan(plan, W);
            int64_t bad = 0, n = 0;
            auto check = [&](size_t a, uint64_t lo, uint64_t hi) { bad += !windowIsSerial(g, w, a, lo, hi); };
            // Off the plan, between two planned reads: a sparse array's keys, then the
            // first array of the plan again in another window length.
            int64_t offFetches = 0;
            for (size_t p = 0; p < plan.size(); ++p) {
                if (offPlan && p == plan.size() / 2) {
                    for (size_t a = 0; a < w.keys.size(); ++a)
                        if (!w.dense[a] && !w.keys[a].empty()) {
                            check(a, 0, w.keys[a].back() + 1);
                            ++offFetches;
                            break;
                        }
                    check(plan[0].a, plan[0].lo, std::min(plan[0].hi, plan[0].lo + W / 2 + 1));
                    ++offFetches;
                }
                for (uint64_t lo = plan[p].lo; lo < plan[p].hi; lo += W, ++n) check(plan[p].a, lo, std::min(plan[p].hi, lo + W));
            }
            g.finish();
            std::lock_guard<std::mutex> lock(m);
            failures += bad;
            ahead += g.fetchesAskedAhead();
            planned += n;
            firstOfPlan = plan.empty() ? 0 : 1;
            // After the off-plan fetches the next planned window was not asked ahead.
            planned -= offPlan && offFetches ? 1 : 0;
        });
        EXPECT_EQ(failures, 0) << "seed " << seed;
        // Every planned window but the very first (and the one right after the fetches
        // off the plan) was asked ahead.
        EXPECT_EQ(ahead, planned - firstOfPlan) << "seed " << seed;
        if (::testing::Test::HasFailure()) return;
    }
}
