#include "core/face_table.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <atomic>
#include <cmath>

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

// --- contacts between boundary faces --------------------------------------------------

namespace hexrefine {

namespace {

using I128 = __int128;

enum class Where { Outside, Corner, Edge, Inside };

struct D3 {
    double x, y, z;
};
D3 operator-(const D3& a, const D3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
D3 operator+(const D3& a, const D3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
D3 operator*(double s, const D3& a) { return {s * a.x, s * a.y, s * a.z}; }
double dot(const D3& a, const D3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

// Within `tol` of the bilinear face q (loop order): a corner, an edge, the inside. The
// closest point on the face by Gauss-Newton from its centre (faces are nearly flat).
Where classifyNear(const D3& s, const D3 (&q)[4], double tol) {
    const double tol2 = tol * tol;
    for (const D3& c : q)
        if (dot(s - c, s - c) <= tol2) return Where::Corner;
    for (int i = 0; i < 4; ++i) {
        const D3 a = q[i], d = q[(i + 1) % 4] - q[i];
        const double dd = dot(d, d);
        if (!(dd > 0)) continue;
        const double t = dot(s - a, d) / dd;
        const D3 r = s - (a + t * d);
        if (t > 0 && t < 1 && dot(r, r) <= tol2) return Where::Edge;
    }
    const D3 e1 = q[1] - q[0], e3 = q[3] - q[0], w = (q[0] - q[1]) + (q[2] - q[3]);
    double u = 0.5, v = 0.5;
    for (int it = 0; it < 16; ++it) {
        const D3 x = q[0] + u * e1 + v * e3 + (u * v) * w, r = x - s;
        const D3 xu = e1 + v * w, xv = e3 + u * w;
        const double a = dot(xu, xu), b = dot(xu, xv), c = dot(xv, xv), det = a * c - b * b;
        if (!(det > 0)) return Where::Outside;
        const double gu = dot(xu, r), gv = dot(xv, r);
        u = std::clamp(u - (c * gu - b * gv) / det, -1.0, 2.0);
        v = std::clamp(v - (a * gv - b * gu) / det, -1.0, 2.0);
    }
    const D3 r = q[0] + u * e1 + v * e3 + (u * v) * w - s;
    return u > 0 && u < 1 && v > 0 && v < 1 && dot(r, r) <= tol2 ? Where::Inside : Where::Outside;
}

I128 idot(const Key& a, const Key& b) { return I128(a.x) * b.x + I128(a.y) * b.y + I128(a.z) * b.z; }
bool crossIsZero(const Key& a, const Key& b) {
    return I128(a.y) * b.z == I128(a.z) * b.y && I128(a.z) * b.x == I128(a.x) * b.z &&
           I128(a.x) * b.y == I128(a.y) * b.x;
}

// Exactly, on integer points: components of s - q[0] and q[i] - q[0] below 2^40.
Where classifyExact(const Key& s, const std::array<Key, 4>& q, int64_t extent) {
    for (const Key& c : q)
        if (c == s) return Where::Corner;
    for (int i = 0; i < 4; ++i) {
        const Key d = q[(i + 1) % 4] - q[i], v = s - q[i];
        if (!crossIsZero(d, v)) continue;
        const I128 t = idot(v, d);
        if (t > 0 && t < idot(d, d)) return Where::Edge;
    }
    // The diagonals' cross product: normal to a flat face, zero for a degenerate one.
    const Key d1 = q[2] - q[0], d2 = q[3] - q[1];
    const I128 n[3] = {I128(d1.y) * d2.z - I128(d1.z) * d2.y, I128(d1.z) * d2.x - I128(d1.x) * d2.z,
                       I128(d1.x) * d2.y - I128(d1.y) * d2.x};
    if (n[0] == 0 && n[1] == 0 && n[2] == 0) return Where::Outside;
    auto ndot = [&](const Key& a) { return n[0] * a.x + n[1] * a.y + n[2] * a.z; };
    if (ndot(q[1] - q[0]) != 0) {
        // A warped face: its inside within a tolerance far below one unit.
        D3 dq[4];
        for (int i = 0; i < 4; ++i) dq[i] = {double(q[i].x - q[0].x), double(q[i].y - q[0].y), double(q[i].z - q[0].z)};
        const D3 ds{double(s.x - q[0].x), double(s.y - q[0].y), double(s.z - q[0].z)};
        return classifyNear(ds, dq, std::min(0.25, 1e-9 * double(extent))) == Where::Inside ? Where::Inside
                                                                                             : Where::Outside;
    }
    if (ndot(s - q[0]) != 0) return Where::Outside;
    // Flat: strictly inside the polygon (the edges are done), in the plane of the two axes
    // the normal leans on least; the crossing count of a ray toward +u.
    auto mag = [](I128 x) { return x < 0 ? -x : x; };
    const int drop = mag(n[0]) >= mag(n[1]) && mag(n[0]) >= mag(n[2]) ? 0 : (mag(n[1]) >= mag(n[2]) ? 1 : 2);
    const int ua = drop == 0 ? 1 : 0, va = drop == 2 ? 1 : 2;
    bool inside = false;
    for (int i = 0; i < 4; ++i) {
        const Key& a = q[i];
        const Key& b = q[(i + 1) % 4];
        if ((a[va] > s[va]) == (b[va] > s[va])) continue;
        const I128 t = I128(s[va] - a[va]) * (b[ua] - a[ua]) - I128(s[ua] - a[ua]) * (b[va] - a[va]);
        if (b[va] > a[va] ? t > 0 : t < 0) inside = !inside;
    }
    return inside ? Where::Inside : Where::Outside;
}

// Points to look up: boundary nodes and face centres, in 4x units (centres exact),
// sorted along a Morton curve of 21 bits per axis for box queries.
struct Sample {
    Key p;
    uint32_t id;
    bool centre;
};

uint64_t spread21(uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffull;
    v = (v | v << 16) & 0x1f0000ff0000ffull;
    v = (v | v << 8) & 0x100f00f00f00f00full;
    v = (v | v << 4) & 0x10c30c30c30c30c3ull;
    v = (v | v << 2) & 0x1249249249249249ull;
    return v;
}

class SampleIndex {
public:
    SampleIndex(std::vector<Sample> samples) : s_(std::move(samples)) {
        if (s_.empty()) return;
        lo_ = hi_ = s_[0].p;
        for (const Sample& x : s_)
            for (int a = 0; a < 3; ++a) lo_[a] = std::min(lo_[a], x.p[a]), hi_[a] = std::max(hi_[a], x.p[a]);
        uint64_t range = 0;
        for (int a = 0; a < 3; ++a) range = std::max(range, uint64_t(hi_[a] - lo_[a]));
        while ((range >> shift_) >= (uint64_t(1) << 21)) ++shift_;
        std::vector<std::pair<uint64_t, size_t>> order(s_.size());
        tbb::parallel_for(size_t(0), s_.size(), [&](size_t i) { order[i] = {code(s_[i].p), i}; });
        tbb::parallel_sort(order.begin(), order.end());
        std::vector<Sample> sorted(s_.size());
        codes_.resize(s_.size());
        tbb::parallel_for(size_t(0), s_.size(), [&](size_t i) {
            sorted[i] = s_[order[i].second];
            codes_[i] = order[i].first;
        });
        s_ = std::move(sorted);
    }

    // Calls fn(sample) for every sample inside the box [lo, hi].
    template <typename Fn>
    void forEachIn(const Key& lo, const Key& hi, Fn&& fn) const {
        if (s_.empty()) return;
        uint64_t qlo[3], qhi[3];
        for (int a = 0; a < 3; ++a) {
            if (hi[a] < lo_[a] || lo[a] > hi_[a]) return;
            qlo[a] = quant(std::max(lo[a], lo_[a]), a);
            qhi[a] = quant(std::min(hi[a], hi_[a]), a);
        }
        visit(0, {0, 0, 0}, 0, qlo, qhi, lo, hi, fn);
    }

private:
    uint64_t quant(int64_t v, int a) const { return uint64_t(v - lo_[a]) >> shift_; }
    uint64_t code(const Key& p) const { return spread21(quant(p.x, 0)) | spread21(quant(p.y, 1)) << 1 | spread21(quant(p.z, 2)) << 2; }

    template <typename Fn>
    void visit(int depth, std::array<uint64_t, 3> c0, uint64_t prefix, const uint64_t* qlo, const uint64_t* qhi,
               const Key& lo, const Key& hi, Fn& fn) const {
        const uint64_t size = uint64_t(1) << (21 - depth);
        bool within = true;
        for (int a = 0; a < 3; ++a) {
            if (c0[a] > qhi[a] || c0[a] + size - 1 < qlo[a]) return;
            within = within && c0[a] >= qlo[a] && c0[a] + size - 1 <= qhi[a];
        }
        const int bits = 3 * (21 - depth);
        const uint64_t first = prefix << bits, last = first + ((uint64_t(1) << bits) - 1);
        const auto b = std::lower_bound(codes_.begin(), codes_.end(), first);
        const auto e = std::upper_bound(b, codes_.end(), last);
        if (b == e) return;
        if (within || depth == 21 || e - b <= 16) {
            for (auto it = b; it != e; ++it) {
                const Sample& x = s_[size_t(it - codes_.begin())];
                bool in = true;
                for (int a = 0; a < 3; ++a) in = in && x.p[a] >= lo[a] && x.p[a] <= hi[a];
                if (in) fn(x);
            }
            return;
        }
        const uint64_t half = size / 2;
        for (uint64_t c = 0; c < 8; ++c)
            visit(depth + 1, {c0[0] + (c & 1) * half, c0[1] + (c >> 1 & 1) * half, c0[2] + (c >> 2 & 1) * half},
                  prefix << 3 | c, qlo, qhi, lo, hi, fn);
    }

    std::vector<Sample> s_;
    std::vector<uint64_t> codes_;
    Key lo_, hi_;
    int shift_ = 0;
};

Key times4(const Key& k) { return {4 * k.x, 4 * k.y, 4 * k.z}; }

}  // namespace

ContactSearch findBoundaryContacts(const HexMesh& m, const std::vector<std::pair<uint32_t, uint8_t>>& faces,
                                   double tolerance, size_t keep) {
    auto corners = [&](size_t f, std::array<uint32_t, 4>& ids, std::array<Key, 4>& q) {
        const auto& c = m.hexes[faces[f].first];
        for (int k = 0; k < 4; ++k) {
            ids[size_t(k)] = c[kFace[faces[f].second][k]];
            q[size_t(k)] = times4(m.nodes[ids[size_t(k)]]);
        }
    };
    // The samples: every node of a boundary face (in node order), every face's centre.
    AtomicArray<uint8_t> onBoundary = atomicsFilled<uint8_t>(m.nodes.size(), 0);
    tbb::parallel_for(size_t(0), faces.size(), [&](size_t f) {
        for (int k = 0; k < 4; ++k)
            onBoundary[m.hexes[faces[f].first][kFace[faces[f].second][k]]].store(1, std::memory_order_relaxed);
    });
    std::vector<Sample> samples;
    for (size_t n = 0; n < m.nodes.size(); ++n)
        if (onBoundary[n].load(std::memory_order_relaxed)) samples.push_back({times4(m.nodes[n]), uint32_t(n), false});
    const size_t nodeSamples = samples.size();
    samples.resize(nodeSamples + faces.size());
    tbb::parallel_for(size_t(0), faces.size(), [&](size_t f) {
        std::array<uint32_t, 4> ids;
        std::array<Key, 4> q;
        corners(f, ids, q);
        Key sum{0, 0, 0};
        for (int k = 0; k < 4; ++k) sum = sum + m.nodes[ids[size_t(k)]];
        samples[nodeSamples + f] = {sum, uint32_t(f), true};
    });
    const SampleIndex index(std::move(samples));

    // Each face's contacts; per thread the first `keep` touched faces it saw.
    const double tol4 = std::min(4 * tolerance, std::ldexp(1.0, 56));
    const int64_t pad = int64_t(std::ceil(tol4));
    struct Found {
        int64_t faces = 0;
        std::vector<FaceContact> first;  // sorted by face, at most `keep`
    };
    const auto byFace = [](const FaceContact& a, const FaceContact& b) { return a.face < b.face; };
    tbb::enumerable_thread_specific<Found> found;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, faces.size(), 256), [&](const auto& rg) {
        Found& mine = found.local();
        for (size_t f = rg.begin(); f != rg.end(); ++f) {
            std::array<uint32_t, 4> ids;
            std::array<Key, 4> q;
            corners(f, ids, q);
            Key lo = q[0], hi = q[0];
            for (const Key& c : q)
                for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], c[a]), hi[a] = std::max(hi[a], c[a]);
            int64_t extent = 0;
            for (int a = 0; a < 3; ++a) {
                extent = std::max(extent, hi[a] - lo[a]);
                lo[a] -= pad, hi[a] += pad;
            }
            const bool exact = tolerance == 0 && extent < (int64_t(1) << 40);
            const double tol = exact ? 0 : std::max(tol4, 1e-9 * double(extent));
            D3 dq[4];
            for (int i = 0; i < 4; ++i)
                dq[i] = {double(q[i].x - q[0].x), double(q[i].y - q[0].y), double(q[i].z - q[0].z)};
            bool any = false;
            FaceContact best{};
            index.forEachIn(lo, hi, [&](const Sample& x) {
                if (x.centre ? x.id == f : std::find(ids.begin(), ids.end(), x.id) != ids.end()) return;
                const Where w = exact ? classifyExact(x.p, q, extent)
                                      : classifyNear({double(x.p.x - q[0].x), double(x.p.y - q[0].y),
                                                      double(x.p.z - q[0].z)},
                                                     dq, tol);
                if (w != Where::Edge && w != Where::Inside) return;
                const FaceContact c{uint32_t(f), x.id, x.centre, w == Where::Edge};
                // The face's reported contact: nodes before centres, lowest id first.
                if (!any || std::make_pair(c.centre, c.other) < std::make_pair(best.centre, best.other)) best = c;
                any = true;
            });
            if (!any) continue;
            ++mine.faces;
            if (keep == 0) continue;
            if (mine.first.size() == keep && !(best.face < mine.first.back().face)) continue;
            mine.first.insert(std::upper_bound(mine.first.begin(), mine.first.end(), best, byFace), best);
            if (mine.first.size() > keep) mine.first.pop_back();
        }
    });
    ContactSearch out;
    for (const Found& t : found) {
        out.faces += t.faces;
        out.first.insert(out.first.end(), t.first.begin(), t.first.end());
    }
    std::sort(out.first.begin(), out.first.end(), byFace);
    if (out.first.size() > keep) out.first.resize(keep);
    return out;
}

}  // namespace hexrefine
