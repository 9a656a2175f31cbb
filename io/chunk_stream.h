// chunk_stream.h: a big array formatted on every core and written in order.
//
// Items [0, n) are cut into fixed chunks. A batch of chunks is formatted in parallel,
// each chunk into its own buffer, while this thread writes the previous batch: the
// kernel's copy into the page cache (one thread per file) overlaps with formatting
// instead of following it. The bytes depend only on the items, never on the number of
// threads, and memory stays at two batches.
#pragma once

#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <cstddef>
#include <string>
#include <vector>

#include "io/output_file.h"

namespace hexrefine::io {

// Appends a value's bytes (binary formats).
template <typename T>
void appendRaw(std::string& s, const T& v) {
    s.append(reinterpret_cast<const char*>(&v), sizeof v);
}

// format(std::string& out, size_t item) appends item's bytes to out; bytesPerItem, a
// typical (or exact) size, sizes each chunk's buffer once instead of by regrowth.
template <typename Format>
void streamChunks(OutputFile& o, size_t n, size_t bytesPerItem, Format format) {
    constexpr size_t chunk = size_t(1) << 14, perBatch = 32;
    const size_t chunks = (n + chunk - 1) / chunk;
    const size_t batches = (chunks + perBatch - 1) / perBatch;
    std::vector<std::string> buf[2];
    auto fill = [&](size_t b, std::vector<std::string>& parts) {
        const size_t c0 = b * perBatch, c1 = std::min(chunks, c0 + perBatch);
        parts.resize(c1 - c0);
        tbb::parallel_for(c0, c1, [&](size_t c) {
            std::string& s = parts[c - c0];
            s.clear();
            s.reserve(bytesPerItem * chunk);
            for (size_t i = c * chunk; i < std::min(n, (c + 1) * chunk); ++i) format(s, i);
        });
    };
    if (batches == 0) return;
    fill(0, buf[0]);
    for (size_t b = 0; b < batches; ++b) {
        tbb::task_group next;
        if (b + 1 < batches) next.run([&] { fill(b + 1, buf[(b + 1) & 1]); });
        try {
            for (const std::string& s : buf[b & 1]) o.write(s.data(), s.size());
        } catch (...) {
            next.wait();
            throw;
        }
        next.wait();
    }
}

}  // namespace hexrefine::io
