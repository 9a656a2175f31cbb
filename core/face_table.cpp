#include "core/face_table.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>

#include "core/hex_topology.h"
#include "core/parallel_arrays.h"

namespace hexrefine {

namespace {

bool repeatsNode(const std::array<uint32_t, 8>& c) {
    for (int i = 0; i < 8; ++i)
        for (int j = i + 1; j < 8; ++j)
            if (c[i] == c[j]) return true;
    return false;
}

}  // namespace

FaceTable::FaceTable(const HexMesh& m) {
    const size_t nn = m.nodes.size();
    AtomicArray<uint32_t> count = atomicsFilled<uint32_t>(nn + 1, 0);
    std::atomic<int64_t> degenerate{0};
    tbb::parallel_for(tbb::blocked_range<size_t>(0, m.hexes.size(), 4096), [&](const auto& rg) {
        for (size_t h = rg.begin(); h != rg.end(); ++h) {
            const auto& c = m.hexes[h];
            if (repeatsNode(c)) {
                ++degenerate;
                continue;
            }
            for (int f = 0; f < 6; ++f) {
                uint32_t mn = c[kFace[f][0]];
                for (int k = 1; k < 4; ++k) mn = std::min(mn, c[kFace[f][k]]);
                count[mn].fetch_add(1, std::memory_order_relaxed);
            }
        }
    });
    degenerate_ = degenerate;
    start_ = prefixSums(nn, [&](size_t i) { return uint64_t(count[i].load(std::memory_order_relaxed)); });
    entries_.resize(start_[nn]);
    count = atomicsFilled<uint32_t>(nn + 1, 0);  // now the fill position in each bucket
    tbb::parallel_for(tbb::blocked_range<size_t>(0, m.hexes.size(), 4096), [&](const auto& rg) {
        for (size_t h = rg.begin(); h != rg.end(); ++h) {
            const auto& c = m.hexes[h];
            if (repeatsNode(c)) continue;
            for (int f = 0; f < 6; ++f) {
                uint32_t loop[4];
                int mi = 0;
                for (int k = 0; k < 4; ++k) {
                    loop[k] = c[kFace[f][k]];
                    if (loop[k] < loop[mi]) mi = k;
                }
                FaceEntry e;
                const uint32_t rest[3] = {loop[(mi + 1) % 4], loop[(mi + 2) % 4], loop[(mi + 3) % 4]};
                uint32_t s[3] = {rest[0], rest[1], rest[2]};
                std::sort(s, s + 3);
                for (int k = 0; k < 3; ++k) e.o[k] = s[k];
                for (uint8_t k = 0; k < 3; ++k) {
                    if (s[k] == rest[0]) e.succ = k;
                    if (s[k] == rest[2]) e.pred = k;
                }
                e.hex = uint32_t(h);
                e.face = uint8_t(f);
                const uint32_t mn = loop[mi];
                entries_[start_[mn] + count[mn].fetch_add(1)] = e;
            }
        }
    });
    // Sort each bucket so coinciding faces are adjacent, in a fixed order.
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nn, 1024), [&](const auto& rg) {
        for (size_t n = rg.begin(); n != rg.end(); ++n)
            std::sort(entries_.begin() + long(start_[n]), entries_.begin() + long(start_[n + 1]),
                      [](const FaceEntry& x, const FaceEntry& y) {
                          if (x.o[0] != y.o[0]) return x.o[0] < y.o[0];
                          if (x.o[1] != y.o[1]) return x.o[1] < y.o[1];
                          if (x.o[2] != y.o[2]) return x.o[2] < y.o[2];
                          return x.hex < y.hex;
                      });
    });
}

void FaceTable::forEachGroup(const std::function<void(uint32_t, const FaceEntry*, size_t)>& fn) const {
    const size_t nn = start_.empty() ? 0 : start_.size() - 1;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nn, 1024), [&](const auto& rg) {
        for (size_t n = rg.begin(); n != rg.end(); ++n) {
            const FaceEntry* b = entries_.data() + start_[n];
            const FaceEntry* e = entries_.data() + start_[n + 1];
            for (const FaceEntry* g = b; g != e;) {
                const FaceEntry* ge = g + 1;
                while (ge != e && ge->o[0] == g->o[0] && ge->o[1] == g->o[1] && ge->o[2] == g->o[2]) ++ge;
                fn(uint32_t(n), g, size_t(ge - g));
                g = ge;
            }
        }
    });
}

std::vector<std::pair<uint32_t, uint8_t>> boundaryFaces(const HexMesh& mesh) {
    FaceTable table(mesh);
    tbb::enumerable_thread_specific<std::vector<std::pair<uint32_t, uint8_t>>> found;
    table.forEachGroup([&](uint32_t, const FaceEntry* g, size_t k) {
        if (k == 1) found.local().push_back({g->hex, g->face});
    });
    std::vector<std::pair<uint32_t, uint8_t>> out;
    for (auto& v : found) out.insert(out.end(), v.begin(), v.end());
    std::sort(out.begin(), out.end());
    return out;
}

}  // namespace hexrefine
