#include "core/validate.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <mutex>
#include <sstream>
#include <unordered_set>

#include "core/face_table.h"
#include "core/hex_topology.h"
#include "core/parallel_arrays.h"
#include "core/quality.h"
#include "core/units.h"

namespace hexrefine {

namespace {

// Hex corner positions relative to corner 0, in base-cell units (exact differences).
HexPoints localPoints(const HexMesh& m, size_t h) {
    const auto& c = m.hexes[h];
    const Key& o = m.nodes[c[0]];
    const double s = 1.0 / double(int64_t(1) << m.unitShift);
    HexPoints p;
    for (int i = 0; i < 8; ++i) {
        const Key d = m.nodes[c[i]] - o;
        p[i] = {double(d.x) * s, double(d.y) * s, double(d.z) * s};
    }
    return p;
}

using I128 = __int128;

// The first few problems of each kind, chosen by a fixed key (a hex, face or node index)
// and listed by kind, then key: the same list for any thread count.
class ProblemLog {
public:
    enum Kind { Duplicate, Degenerate, Open, OverShared, Misoriented, Hanging, Inverted, Oversized, Coverage,
                StoredSJ, Level, kKinds };
    static constexpr size_t kPerKind = 3, kTotal = kProblemsListed;

    ProblemLog() {
        for (auto& t : threshold_) t.store(UINT64_MAX, std::memory_order_relaxed);
    }
    // Thread-safe; `message` is called only when the problem is kept for now.
    template <typename Message>
    void add(Kind k, uint64_t key, Message&& message) {
        if (key >= threshold_[k].load(std::memory_order_relaxed)) return;
        std::lock_guard<std::mutex> lock(mutex_);
        auto& v = kept_[k];
        if (v.size() == kPerKind && key >= v.back().first) return;
        v.insert(std::upper_bound(v.begin(), v.end(), key, [](uint64_t x, const auto& e) { return x < e.first; }),
                 {key, message()});
        if (v.size() > kPerKind) v.pop_back();
        if (v.size() == kPerKind) threshold_[k].store(v.back().first, std::memory_order_relaxed);
    }
    std::vector<std::string> list() const {
        std::vector<std::string> out;
        for (const auto& v : kept_)
            for (const auto& e : v)
                if (out.size() < kTotal) out.push_back(e.second);
        return out;
    }

private:
    std::mutex mutex_;
    std::array<std::vector<std::pair<uint64_t, std::string>>, kKinds> kept_;
    std::array<std::atomic<uint64_t>, kKinds> threshold_;
};

// 12 x the domain's volume in units^3, exactly, when it fits in an ExactSum.
bool domainVolume12(const GridSpec& grid, int unitShift, ExactSum& out) {
    I128 p = 12;
    for (int a = 0; a < 3; ++a) {
        const int64_t d = grid.dims[size_t(a)];
        if (d < 0 || d >= (int64_t(1) << 30)) return false;
        p *= d;
    }
    const int s = 3 * unitShift;  // p < 2^94
    if (s < 0 || s > 3 * 40) return false;
    if (s >= 64) {
        out.high = p << (s - 64);
        out.low = 0;
    } else {
        out.high = s == 0 ? p >> 64 : p >> (64 - s);
        out.low = uint64_t(uint64_t(p) << s);
    }
    return true;
}

// Corners relative to corner 0; false when one is too far for exact arithmetic.
bool relativeKeys(const HexMesh& m, size_t h, HexKeys& rel) {
    const auto& c = m.hexes[h];
    const Key& o = m.nodes[c[0]];
    bool ok = true;
    for (int i = 0; i < 8; ++i) {
        rel[i] = m.nodes[c[i]] - o;
        for (int a = 0; a < 3; ++a) ok = ok && rel[i][a] > -kExactLimit && rel[i][a] < kExactLimit;
    }
    return ok;
}

// The hex is the axis-aligned box spanned by rel[6] in VTK corner order (most hexes are;
// an axis may point either way).
bool isBox(const HexKeys& rel) {
    const Key& d = rel[6];
    for (int i = 0; i < 8; ++i)
        if (rel[i] != Key{kCorner[i][0] * d.x, kCorner[i][1] * d.y, kCorner[i][2] * d.z}) return false;
    return true;
}

// Bits below a level's cell that its templates' nodes may use: each of the three passes
// adds midpoints of the sub-hexes before it (a bit each), a 3-template's merge quarter
// points of one (two more). The property tests' meshes use four.
constexpr int kTemplateBits = 5;

// Why hex h's level and template disagree with its shape on the lattice, or null.
// Base cells (level 0) and uniform children (level >= 1) are the aligned cube of their
// level; template hexes lie in the level-L cell of their centroid, widened by the quarter
// cell a 3-template's merge moves nodes by; every node is on the level's template grid.
const char* levelMismatch(const HexMesh& m, size_t h, const Key& lo, const Key& hi, const Key& centroid, bool box) {
    const int L = m.level[h];
    const int t = int(m.origin[h]);
    if (t >= kHexOriginCount) return "its template value is not a template";
    if (L > m.unitShift - kSubBits) return "its level is deeper than the file's lattice allows";
    const int64_t F = int64_t(1) << (m.unitShift - L);
    const int64_t grain = (F >> kTemplateBits) - 1;
    for (uint32_t n : m.hexes[h])
        for (int a = 0; a < 3; ++a)
            if (m.nodes[n][a] & grain) return "a node of it is off the grid of its level's templates";
    bool cube = box;
    for (int a = 0; a < 3 && cube; ++a) cube = hi[a] - lo[a] == F && (lo[a] & (F - 1)) == 0;
    if (HexOrigin(t) == HexOrigin::Base) return L == 0 ? (cube ? nullptr : "it is marked a base cell but is not one")
                                                       : "it is marked a base cell at a level above 0";
    if (HexOrigin(t) == HexOrigin::Uniform)
        return L == 0 ? "it is marked a uniform child at level 0"
                      : (cube ? nullptr : "it is marked a uniform child but is not its level's cube");
    if (cube) return "it is marked a template's hex but is a whole cell of its level";
    for (int a = 0; a < 3; ++a) {
        const int64_t c = (centroid[a] >> (m.unitShift - L)) * F;
        if (lo[a] < c - F / 4 || hi[a] > c + F + F / 4) return "it does not lie in a cell of its level";
    }
    return nullptr;
}

}  // namespace

BigVector<float> scaledJacobians(const HexMesh& m) {
    BigVector<float> sj(m.hexes.size());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, m.hexes.size(), 4096), [&](const auto& r) {
        for (size_t h = r.begin(); h != r.end(); ++h) sj[h] = float(scaledJacobian(localPoints(m, h)));
    });
    return sj;
}

void QualitySums::add(const QualitySums& o) {
    minSJ = std::min(minSJ, o.minSJ);
    maxSJ = std::max(maxSJ, o.maxSJ);
    for (size_t b = 0; b < histogram.size(); ++b) histogram[b] += o.histogram[b];
    below02 += o.below02;
    below04 += o.below04;
    nonPositive += o.nonPositive;
    count += o.count;
    sum += o.sum;
}

QualityStats QualitySums::stats() const {
    QualityStats q;
    if (count == 0) return q;
    q.minSJ = minSJ;
    q.maxSJ = maxSJ;
    q.histogram = histogram;
    q.below02 = below02;
    q.below04 = below04;
    q.nonPositive = nonPositive;
    q.meanSJ = std::ldexp(double(sum), -60) / double(count);
    return q;
}

// llround(ldexp(v, 60)) without the library calls: for 2^-37 <= |v| < 4, v * 2^60 is an
// integer (a float's 24 bits end at 2^-60 or above) that fits, so the conversion is
// exact; smaller values, and NaN, take the calls. The same for every value.
int64_t fixedPoint60(float v) {
    const float a = std::fabs(v);
    if (a >= 0x1p-37f && a < 4.0f) return int64_t(double(v) * 0x1p60);
    return std::llround(std::ldexp(double(v), 60));
}

// clamp(floor(10 v), 0, 9) without the call: int() is floor on (0, 9); at or below 0, or
// NaN, the bin is 0, and at or past 9 it is 9.
int histogramBin(float v) {
    const double x = double(v) * 10.0;
    return x >= 9.0 ? 9 : x > 0.0 ? int(x) : 0;
}

namespace {

// The bins' lower edges as floats: histogramBin(v) >= k iff v >= kBinEdge[k] (for k of 1
// to 9; 10 v is exact in double, so the edge is the least float of 10 v >= k).
std::array<float, 10> binEdges() {
    std::array<float, 10> e{};
    for (int k = 1; k < 10; ++k) {
        float v = float(k) / 10.0f;
        while (double(std::nextafter(v, -1.0f)) * 10.0 >= double(k)) v = std::nextafter(v, -1.0f);
        while (double(v) * 10.0 < double(k)) v = std::nextafter(v, 2.0f);
        e[size_t(k)] = v;
    }
    return e;
}
const std::array<float, 10> kBinEdge = binEdges();

}  // namespace

QualitySums qualitySums(const BigVector<float>& sj) {
    constexpr size_t kChunk = size_t(1) << 16;
    const size_t chunks = (sj.size() + kChunk - 1) / kChunk;
    std::vector<QualitySums> part(chunks);
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        const float* v = sj.data() + c * kChunk;
        const size_t n = std::min(sj.size(), (c + 1) * kChunk) - c * kChunk;
        // The counts by comparisons alone, which the compiler runs on several values at
        // once (a bin incremented value by value waits on the last increment of the same
        // bin, and the extremes keep a loop from being vectorised): at or above each bin's
        // edge, below 0.2 and 0.4, not above 0. Half the time of one loop for all.
        const std::array<float, 10> edge = kBinEdge;
        int32_t atLeast[10] = {}, b02 = 0, b04 = 0, np = 0;
        for (size_t i = 0; i < n; ++i) {
            const float x = v[i];
            for (int k = 1; k < 10; ++k) atLeast[k] += x >= edge[size_t(k)];
            b02 += x < 0.2f;
            b04 += x < 0.4f;
            np += x <= 0.0f;
        }
        // The extremes of v + 0 (-0 and 0 are one value, whatever order they come in),
        // then the exact sum (in one loop, the extremes waited on the stack across the
        // sum's rare library call).
        float lo = 2.0f, hi = -2.0f;
        for (size_t i = 0; i < n; ++i) {
            const float x = v[i] + 0.0f;
            lo = x < lo ? x : lo;
            hi = x > hi ? x : hi;
        }
        __int128 sum = 0;
        for (size_t i = 0; i < n; ++i) sum += fixedPoint60(v[i]);
        QualitySums& p = part[c];
        p.minSJ = double(lo);
        p.maxSJ = double(hi);
        atLeast[0] = int32_t(n);  // NaN and values at or below 0 are in bin 0
        for (int k = 0; k < 10; ++k) p.histogram[size_t(k)] = atLeast[k] - (k < 9 ? atLeast[k + 1] : 0);
        p.below02 = b02;
        p.below04 = b04;
        p.nonPositive = np;
        p.count = int64_t(n);
        p.sum = sum;
    });
    QualitySums q;
    for (const QualitySums& p : part) q.add(p);
    return q;
}

QualityStats qualityStats(const BigVector<float>& sj) { return qualitySums(sj).stats(); }

CoverageFn coverageFromBaseLevels(const GridSpec& grid, int unitShift, const std::vector<uint8_t>& levels) {
    if (int64_t(levels.size()) != grid.cellCount()) return {};
    return [grid, unitShift, &levels](const Key& p) {
        int64_t c[3];
        for (int a = 0; a < 3; ++a) c[a] = std::clamp<int64_t>(p[a] >> unitShift, 0, grid.dims[size_t(a)] - 1);
        return int(levels[size_t(c[0] + grid.dims[0] * (c[1] + grid.dims[1] * c[2]))]);
    };
}

CoverageFn coverageFromSplitCells(int unitShift, const std::vector<std::array<int32_t, 4>>& cells) {
    auto sets = std::make_shared<std::vector<std::unordered_set<Key, KeyHash>>>();
    for (const auto& r : cells) {
        if (r[0] < 0) continue;
        if (int(sets->size()) <= r[0]) sets->resize(size_t(r[0]) + 1);
        (*sets)[size_t(r[0])].insert({r[1], r[2], r[3]});
    }
    return [sets, unitShift](const Key& p) {
        for (int L = int(sets->size()) - 1; L >= 0; --L) {
            const int s = unitShift - L;
            if ((*sets)[size_t(L)].count({p.x >> s, p.y >> s, p.z >> s})) return L + 1;
        }
        return 0;
    };
}

ValidationReport validateMesh(const HexMesh& m, const std::vector<uint8_t>* baseLevels, const BigVector<float>* sj) {
    ValidateOptions o;
    if (baseLevels) o.coverage = coverageFromBaseLevels(m.grid, m.unitShift, *baseLevels);
    o.sj = sj;
    return validate(m, o);
}

ValidationReport validate(const HexMesh& m, const ValidateOptions& options) {
    ValidationReport r;
    const bool boxDomain = options.boxDomain;
    r.boxDomain = boxDomain;
    r.hexes = int64_t(m.hexes.size());
    r.nodes = int64_t(m.nodes.size());
    ProblemLog log;
    auto keyStr = [&](const Key& k) {  // the physical position
        const double s = m.grid.cellSize / double(int64_t(1) << m.unitShift);
        std::ostringstream o;
        o << "(" << m.grid.origin[0] + double(k.x) * s << "," << m.grid.origin[1] + double(k.y) * s << ","
          << m.grid.origin[2] + double(k.z) * s << ")";
        return o.str();
    };
    // Hexes by their id in the whole mesh (a rank's part: options.hexIds).
    auto gid = [&](size_t h) { return options.hexIds ? uint64_t((*options.hexIds)[h]) : uint64_t(h); };
    auto hexStr = [&](size_t h) { return "hex " + std::to_string(gid(h)); };
    std::array<int64_t, 3> extent;
    for (int a = 0; a < 3; ++a) extent[a] = m.grid.dims[a] << m.unitShift;

    // Nodes: unique keys, all used.
    {
        BigVector<Key> sorted(m.nodes.size());
        tbb::parallel_for(size_t(0), sorted.size(), [&](size_t i) { sorted[i] = m.nodes[i]; });
        tbb::parallel_sort(sorted.begin(), sorted.end());
        r.duplicateNodes = tbb::parallel_reduce(
            tbb::blocked_range<size_t>(1, std::max<size_t>(1, sorted.size()), 1 << 14), int64_t(0),
            [&](const auto& rg, int64_t d) {
                for (size_t i = rg.begin(); i != rg.end(); ++i)
                    if (sorted[i] == sorted[i - 1]) {
                        ++d;
                        log.add(ProblemLog::Duplicate, i, [&] { return "duplicate node at " + keyStr(sorted[i]); });
                    }
                return d;
            },
            [](int64_t a, int64_t b) { return a + b; });
        AtomicArray<uint8_t> used = atomicsFilled<uint8_t>(m.nodes.size(), 0);
        tbb::parallel_for(size_t(0), m.hexes.size(), [&](size_t h) {
            for (uint32_t n : m.hexes[h]) used[n].store(1, std::memory_order_relaxed);
        });
        r.unusedNodes = tbb::parallel_reduce(
            tbb::blocked_range<size_t>(0, used.size(), 1 << 14), int64_t(0),
            [&](const auto& rg, int64_t k) {
                for (size_t n = rg.begin(); n != rg.end(); ++n) k += !used[n].load(std::memory_order_relaxed);
                return k;
            },
            [](int64_t a, int64_t b) { return a + b; });
    }

    // Faces: coinciding ones grouped.
    std::vector<std::pair<uint32_t, uint8_t>> boundary;
    {
        FaceTable faces(m);
        r.degenerateHexes = faces.degenerateHexes();
        struct Tally {
            int64_t unmatched = 0, over = 0, misoriented = 0;
            std::vector<std::pair<uint32_t, uint8_t>> boundary;
        };
        tbb::enumerable_thread_specific<Tally> tallies;
        auto faceKey = [&](const FaceEntry& e) { return gid(e.hex) << 3 | e.face; };
        const auto* across = options.acrossCut;
        faces.forEachGroup([&](uint32_t n, const FaceEntry* g, size_t k) {
            Tally& t = tallies.local();
            if (k == 1) {
                if (across && std::binary_search(across->begin(), across->end(), std::make_pair(g->hex, g->face))) return;
                t.boundary.push_back({g->hex, g->face});
                if (!boxDomain) return;
                // Must lie on the domain boundary.
                const Key* q[4] = {&m.nodes[n], &m.nodes[g->o[0]], &m.nodes[g->o[1]], &m.nodes[g->o[2]]};
                bool onBoundary = false;
                for (int a = 0; a < 3 && !onBoundary; ++a) {
                    const int64_t v = (*q[0])[a];
                    if (v != 0 && v != extent[a]) continue;
                    bool same = true;
                    for (int i = 1; i < 4; ++i) same = same && (*q[i])[a] == v;
                    onBoundary = same;
                }
                if (onBoundary) return;
                ++t.unmatched;
                log.add(ProblemLog::Open, faceKey(*g), [&] {
                    return "open face of " + hexStr(g->hex) + " inside the domain at " + keyStr(m.nodes[n]);
                });
            } else if (k == 2) {
                if (g[0].succ == g[1].pred && g[0].pred == g[1].succ) return;
                ++t.misoriented;
                log.add(ProblemLog::Misoriented, faceKey(g[0]), [&] {
                    return "hexes " + std::to_string(gid(g[0].hex)) + " and " + std::to_string(gid(g[1].hex)) +
                           " share a face with the same orientation";
                });
            } else {
                ++t.over;
                log.add(ProblemLog::OverShared, faceKey(g[0]),
                        [&] { return std::to_string(k) + " hexes share one face at " + keyStr(m.nodes[n]); });
            }
        });
        for (Tally& t : tallies) {
            r.unmatchedInteriorFaces += t.unmatched;
            r.overSharedFaces += t.over;
            r.misorientedFaces += t.misoriented;
            boundary.insert(boundary.end(), t.boundary.begin(), t.boundary.end());
        }
    }
    std::sort(boundary.begin(), boundary.end());
    r.boundaryFaces = int64_t(boundary.size());

    // Hanging nodes and T-junctions: boundary faces that other boundary faces touch.
    {
        const ContactSearch cs = findBoundaryContacts(m, boundary, options.tolerance, ProblemLog::kPerKind);
        r.hangingFaces = cs.faces;
        for (const FaceContact& c : cs.first) {
            const auto [h, f] = boundary[c.face];
            const std::string face = std::string(c.onEdge ? "on an edge of" : "inside") + " the " +
                                     std::string("-x+x-y+y-z+z").substr(size_t(2 * f), 2) + " face of " + hexStr(h);
            log.add(ProblemLog::Hanging, c.face, [&] {
                return c.centre ? "the centre of a boundary face of " + hexStr(boundary[c.other].first) + " lies " +
                                      face + " (overlapping boundary faces)"
                                : "node " + std::to_string(c.other) + " at " + keyStr(m.nodes[c.other]) + " lies " +
                                      face + " (a hanging node: the faces there do not match)";
            });
        }
    }

    // Scaled Jacobians, and the stored ones compared.
    BigVector<float> own;
    const BigVector<float>* sj = options.sj;
    if (!sj || sj->size() != m.hexes.size()) {
        own = scaledJacobians(m);
        sj = &own;
    }
    r.qualitySums = qualitySums(*sj);
    r.quality = r.qualitySums.stats();
    const BigVector<float>* stored = options.storedSJ;
    r.sjChecked = stored && stored->size() == m.hexes.size();
    r.levelsChecked = options.checkLevels && m.level.size() == m.hexes.size() &&
                      m.origin.size() == m.hexes.size() && m.unitShift >= kSubBits;

    // Jacobians, cell fields, volume and coverage, hex by hex; exact on the keys.
    const int64_t base = int64_t(1) << m.unitShift;
    r.coverageChecked = bool(options.coverage);
    struct Acc {
        ExactSum volume;
        int64_t inverted = 0, oversized = 0, coverage = 0, sj = 0, level = 0;
    };
    tbb::enumerable_thread_specific<Acc> accs;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, m.hexes.size(), 4096), [&](const auto& rg) {
        Acc& acc = accs.local();
        for (size_t h = rg.begin(); h != rg.end(); ++h) {
            const Key& k0 = m.nodes[m.hexes[h][0]];
            if (r.sjChecked && !(std::abs((*stored)[h] - (*sj)[h]) <= options.sjTolerance)) {
                ++acc.sj;
                log.add(ProblemLog::StoredSJ, gid(h), [&] {
                    std::ostringstream o;
                    o << hexStr(h) << " at " << keyStr(k0) << " has a stored scaled Jacobian of " << (*stored)[h]
                      << ", but its shape gives " << (*sj)[h];
                    return o.str();
                });
            }
            HexKeys rel;
            if (!relativeKeys(m, h, rel)) {
                ++acc.oversized;
                log.add(ProblemLog::Oversized, gid(h), [&] {
                    return hexStr(h) + " at " + keyStr(k0) + " spans more than 2^37 lattice units: too large to be a cell";
                });
                if (minCornerJacobian(localPoints(m, h)) <= 0) ++acc.inverted;
                continue;
            }
            const bool box = isBox(rel);
            const I128 boxVolume = box ? I128(rel[6].x) * rel[6].y * rel[6].z : 0;  // signed: axes may be mirrored
            const bool valid = box ? boxVolume > 0 : cornerJacobiansPositive(rel);
            if (!valid) {
                ++acc.inverted;
                log.add(ProblemLog::Inverted, gid(h), [&] {
                    return hexStr(h) + " is inverted (corner Jacobian <= 0) at " + keyStr(k0);
                });
            }
            const I128 v12 = box ? 12 * boxVolume : hexVolume12(rel);
            acc.volume.add(v12);
            if (!r.coverageChecked && !r.levelsChecked) continue;
            Key lo = k0, hi = lo, sum{0, 0, 0};
            for (uint32_t n : m.hexes[h]) {
                const Key& k = m.nodes[n];
                for (int a = 0; a < 3; ++a) {
                    lo[a] = std::min(lo[a], k[a]);
                    hi[a] = std::max(hi[a], k[a]);
                }
                sum = sum + k;
            }
            // The centroid (the vertex mean; inside for any valid hex).
            const Key centroid{sum.x / 8, sum.y / 8, sum.z / 8};
            if (r.levelsChecked)
                if (const char* why = levelMismatch(m, h, lo, hi, centroid, box)) {
                    ++acc.level;
                    log.add(ProblemLog::Level, gid(h), [&] {
                        return hexStr(h) + " at " + keyStr(centroid) + " has level " + std::to_string(m.level[h]) +
                               " and template " + std::to_string(int(m.origin[h])) + ", but " + why;
                    });
                }
            if (!r.coverageChecked) continue;
            const int t = options.coverage(centroid);
            const int64_t size = base >> t;
            bool ok = v12 <= 12 * I128(size) * size * size;
            for (int a = 0; a < 3; ++a) ok = ok && (hi[a] - lo[a]) * 4 <= size * 5;
            if (!ok) {
                ++acc.coverage;
                log.add(ProblemLog::Coverage, gid(h), [&] {
                    return hexStr(h) + " at " + keyStr(centroid) + " is coarser than its target level " +
                           std::to_string(t);
                });
            }
        }
    });
    ExactSum volume;
    for (const Acc& a : accs) {
        volume.add(a.volume);
        r.invertedHexes += a.inverted;
        r.oversizedHexes += a.oversized;
        r.coverageViolations += a.coverage;
        r.sjMismatches += a.sj;
        r.levelMismatches += a.level;
    }
    if (r.degenerateHexes)
        for (size_t h = 0, shown = 0; h < m.hexes.size() && shown < ProblemLog::kPerKind; ++h) {
            const auto& c = m.hexes[h];
            bool repeats = false;
            for (int i = 0; i < 8; ++i)
                for (int j = i + 1; j < 8; ++j) repeats = repeats || c[i] == c[j];
            if (!repeats) continue;
            ++shown;
            log.add(ProblemLog::Degenerate, gid(h), [&] { return hexStr(h) + " repeats a node"; });
        }
    r.volume12 = volume;
    setVolumes(r, m.grid, m.unitShift);
    r.problems = log.list();
    return r;
}

void setVolumes(ValidationReport& r, const GridSpec& grid, int unitShift) {
    const double h3 = std::pow(grid.cellSize, 3);
    r.volume = r.volume12.toDouble() / 12 * std::ldexp(h3, -3 * unitShift);
    r.domainVolume = double(grid.dims[0]) * double(grid.dims[1]) * double(grid.dims[2]) * h3;
    ExactSum domain;
    r.volumeEqual = r.oversizedHexes == 0 && domainVolume12(grid, unitShift, domain) && r.volume12 == domain;
}

std::string formatValidation(const ValidationReport& r) {
    std::ostringstream o;
    o << "hexes " << r.hexes << ", nodes " << r.nodes << "\n";
    o << "conformity: " << (r.conforming() ? "ok" : "FAILED") << " (open interior faces "
      << r.unmatchedInteriorFaces << ", over-shared " << r.overSharedFaces << ", misoriented "
      << r.misorientedFaces << ", faces with hanging nodes " << r.hangingFaces << ", duplicate nodes "
      << r.duplicateNodes << ", degenerate hexes " << r.degenerateHexes << ", unused nodes " << r.unusedNodes
      << ")\n";
    o << "jacobian: " << (r.invertedHexes == 0 && r.oversizedHexes == 0 ? "ok" : "FAILED") << " (inverted hexes "
      << r.invertedHexes;
    if (r.oversizedHexes) o << ", hexes too large for the lattice " << r.oversizedHexes;
    o << ")\n";
    o << "scaled jacobian: min " << r.quality.minSJ << ", mean " << r.quality.meanSJ << ", below 0.2: "
      << r.quality.below02 << ", below 0.4: " << r.quality.below04 << "\n";
    if (r.sjChecked || r.levelsChecked) {
        o << "cell fields: " << (r.sjMismatches == 0 && r.levelMismatches == 0 ? "ok" : "FAILED") << " (";
        if (r.sjChecked) o << "stored scaled_jacobian differs on " << r.sjMismatches << " hexes";
        if (r.sjChecked && r.levelsChecked) o << ", ";
        if (r.levelsChecked) o << "level/template inconsistent on " << r.levelMismatches << " hexes";
        o << ")\n";
    } else {
        o << "cell fields: not checked (none stored)\n";
    }
    if (r.coverageChecked)
        o << "coverage: " << (r.coverageViolations == 0 ? "ok" : "FAILED") << " (violations "
          << r.coverageViolations << ")\n";
    else
        o << "coverage: not checked (no target levels)\n";
    o.precision(12);
    if (r.boxDomain)
        o << "volume: " << (r.volumeMatches() ? "ok" : "FAILED") << " (" << r.volume << " of "
          << r.domainVolume << ")\n";
    else
        o << "volume: " << r.volume << " (no domain box recorded: not checked); boundary faces "
          << r.boundaryFaces << "\n";
    for (const auto& p : r.problems) o << "  " << p << "\n";
    return o.str();
}

}  // namespace hexrefine
