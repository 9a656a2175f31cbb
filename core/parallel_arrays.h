// parallel_arrays.h: big per-node or per-hex arrays set up on every core.
//
// Flags and counters that many threads set are atomics; a BigVector of them is sized
// without being touched (core/big_vector.h), then filled here in parallel, so its pages
// are first touched on every core. Offsets into grouped data come from prefix sums over
// fixed chunks: the same result for any thread count.
#pragma once

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <vector>

#include "core/big_vector.h"

namespace hexrefine {

template <typename T>
using AtomicArray = BigVector<std::atomic<T>>;

// n atomics, each set to v.
template <typename T>
AtomicArray<T> atomicsFilled(size_t n, T v) {
    AtomicArray<T> a(n);
    tbb::parallel_for(size_t(0), n, [&](size_t i) { a[i].store(v, std::memory_order_relaxed); });
    return a;
}

// first[i] = count(0) + ... + count(i - 1), for i = 0 .. n.
template <typename Count>
BigVector<uint64_t> prefixSums(size_t n, Count count) {
    constexpr size_t kChunk = size_t(1) << 15;
    BigVector<uint64_t> first(n + 1);
    const size_t chunks = (n + kChunk - 1) / kChunk;
    std::vector<uint64_t> chunkStart(chunks + 1, 0);
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        uint64_t sum = 0;
        for (size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) sum += count(i);
        chunkStart[c + 1] = sum;
    });
    for (size_t c = 0; c < chunks; ++c) chunkStart[c + 1] += chunkStart[c];
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        uint64_t at = chunkStart[c];
        for (size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
            first[i] = at;
            at += count(i);
        }
    });
    first[n] = chunkStart[chunks];
    return first;
}

}  // namespace hexrefine
