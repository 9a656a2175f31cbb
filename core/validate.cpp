#include "core/validate.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <sstream>
#include <unordered_set>

#include "core/face_table.h"
#include "core/hex_topology.h"
#include "core/parallel_arrays.h"
#include "core/quality.h"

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


}  // namespace

BigVector<float> scaledJacobians(const HexMesh& m) {
    BigVector<float> sj(m.hexes.size());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, m.hexes.size(), 4096), [&](const auto& r) {
        for (size_t h = r.begin(); h != r.end(); ++h) sj[h] = float(scaledJacobian(localPoints(m, h)));
    });
    return sj;
}

QualityStats qualityStats(const BigVector<float>& sj) {
    QualityStats q;
    if (sj.empty()) return q;
    // Fixed chunks, combined in order: the same figures (to the last bit of the mean)
    // for any thread count.
    constexpr size_t kChunk = size_t(1) << 16;
    const size_t chunks = (sj.size() + kChunk - 1) / kChunk;
    std::vector<QualityStats> part(chunks);
    std::vector<double> sums(chunks, 0.0);
    tbb::parallel_for(size_t(0), chunks, [&](size_t c) {
        QualityStats& p = part[c];
        p.minSJ = 2;
        p.maxSJ = -2;
        double sum = 0;
        for (size_t i = c * kChunk; i < std::min(sj.size(), (c + 1) * kChunk); ++i) {
            const float v = sj[i];
            p.minSJ = std::min(p.minSJ, double(v));
            p.maxSJ = std::max(p.maxSJ, double(v));
            sum += v;
            const int b = int(std::floor(double(v) * 10.0));
            p.histogram[size_t(std::clamp(b, 0, 9))]++;
            if (v < 0.2f) ++p.below02;
            if (v < 0.4f) ++p.below04;
            if (v <= 0.0f) ++p.nonPositive;
        }
        sums[c] = sum;
    });
    q.minSJ = 2;
    q.maxSJ = -2;
    double sum = 0;
    for (size_t c = 0; c < chunks; ++c) {
        const QualityStats& p = part[c];
        q.minSJ = std::min(q.minSJ, p.minSJ);
        q.maxSJ = std::max(q.maxSJ, p.maxSJ);
        sum += sums[c];
        for (size_t b = 0; b < q.histogram.size(); ++b) q.histogram[b] += p.histogram[b];
        q.below02 += p.below02;
        q.below04 += p.below04;
        q.nonPositive += p.nonPositive;
    }
    q.meanSJ = sum / double(sj.size());
    return q;
}

bool ValidationReport::volumeMatches() const {
    return std::abs(volume - domainVolume) <= 1e-9 * std::max(1.0, domainVolume);
}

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
    const BigVector<float>* sjIn = options.sj;
    r.boxDomain = boxDomain;
    r.hexes = int64_t(m.hexes.size());
    r.nodes = int64_t(m.nodes.size());
    std::mutex problemMutex;
    auto problem = [&](const std::string& s) {
        std::lock_guard<std::mutex> lock(problemMutex);
        if (r.problems.size() < 20) r.problems.push_back(s);
    };
    auto keyStr = [&](const Key& k) {
        const double s = 1.0 / double(int64_t(1) << m.unitShift);
        std::ostringstream o;
        o << "(" << double(k.x) * s << "," << double(k.y) * s << "," << double(k.z) * s << ")";
        return o.str();
    };
    std::array<int64_t, 3> extent;
    for (int a = 0; a < 3; ++a) extent[a] = m.grid.dims[a] << m.unitShift;

    // Nodes: unique keys, all used.
    {
        BigVector<Key> sorted(m.nodes.size());
        tbb::parallel_for(size_t(0), sorted.size(), [&](size_t i) { sorted[i] = m.nodes[i]; });
        tbb::parallel_sort(sorted.begin(), sorted.end());
        // Duplicates counted in parallel; the first (smallest) one is reported.
        using Dup = std::pair<int64_t, size_t>;  // count, first index
        const Dup dup = tbb::parallel_reduce(
            tbb::blocked_range<size_t>(1, std::max<size_t>(1, sorted.size()), 1 << 14), Dup{0, SIZE_MAX},
            [&](const auto& rg, Dup d) {
                for (size_t i = rg.begin(); i != rg.end(); ++i)
                    if (sorted[i] == sorted[i - 1]) {
                        ++d.first;
                        d.second = std::min(d.second, i);
                    }
                return d;
            },
            [](Dup a, Dup b) { return Dup{a.first + b.first, std::min(a.second, b.second)}; });
        r.duplicateNodes = dup.first;
        if (dup.first) problem("duplicate node at " + keyStr(sorted[dup.second]));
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
    FaceTable faces(m);
    r.degenerateHexes = faces.degenerateHexes();
    if (r.degenerateHexes) problem(std::to_string(r.degenerateHexes) + " hexes repeat a node");
    struct Tally {
        int64_t unmatched = 0, over = 0, misoriented = 0, boundary = 0;
    };
    tbb::enumerable_thread_specific<Tally> tallies;
    faces.forEachGroup([&](uint32_t n, const FaceEntry* g, size_t k) {
        Tally& t = tallies.local();
        if (k == 1 && !boxDomain) {
            ++t.boundary;
        } else if (k == 1) {
            // Must lie on the domain boundary.
            ++t.boundary;
            const Key* q[4] = {&m.nodes[n], &m.nodes[g->o[0]], &m.nodes[g->o[1]], &m.nodes[g->o[2]]};
            bool onBoundary = false;
            for (int a = 0; a < 3 && !onBoundary; ++a) {
                const int64_t v = (*q[0])[a];
                if (v != 0 && v != extent[a]) continue;
                bool same = true;
                for (int i = 1; i < 4; ++i) same = same && (*q[i])[a] == v;
                onBoundary = same;
            }
            if (!onBoundary && t.unmatched++ < 3)
                problem("open face of hex " + std::to_string(g->hex) + " inside the domain at " + keyStr(m.nodes[n]));
        } else if (k == 2) {
            if (!(g[0].succ == g[1].pred && g[0].pred == g[1].succ) && t.misoriented++ < 3)
                problem("hexes " + std::to_string(g[0].hex) + " and " + std::to_string(g[1].hex) +
                        " share a face with the same orientation");
        } else if (t.over++ < 3) {
            problem(std::to_string(k) + " hexes share one face at " + keyStr(m.nodes[n]));
        }
    });
    for (const Tally& t : tallies) {
        r.unmatchedInteriorFaces += t.unmatched;
        r.overSharedFaces += t.over;
        r.misorientedFaces += t.misoriented;
        r.boundaryFaces += t.boundary;
    }

    // Jacobians, volume and coverage.
    BigVector<float> own;
    const BigVector<float>* sj = sjIn;
    if (!sj || sj->size() != m.hexes.size()) {
        own = scaledJacobians(m);
        sj = &own;
    }
    r.quality = qualityStats(*sj);
    const int64_t base = int64_t(1) << m.unitShift;
    r.coverageChecked = bool(options.coverage);
    struct Acc {
        double volume = 0;
        int64_t inverted = 0, coverage = 0;
    };
    tbb::enumerable_thread_specific<Acc> accs;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, m.hexes.size(), 4096), [&](const auto& rg) {
        Acc& acc = accs.local();
        for (size_t h = rg.begin(); h != rg.end(); ++h) {
            const HexPoints p = localPoints(m, h);
            if (minCornerJacobian(p) <= 0) {
                if (acc.inverted++ < 3)
                    problem("hex " + std::to_string(h) + " is inverted (corner Jacobian <= 0) at " +
                            keyStr(m.nodes[m.hexes[h][0]]));
            }
            const double v = hexVolume(p);
            acc.volume += v;
            if (!r.coverageChecked) continue;
            Key lo = m.nodes[m.hexes[h][0]], hi = lo, sum{0, 0, 0};
            for (uint32_t n : m.hexes[h]) {
                const Key& k = m.nodes[n];
                for (int a = 0; a < 3; ++a) {
                    lo[a] = std::min(lo[a], k[a]);
                    hi[a] = std::max(hi[a], k[a]);
                }
                sum = sum + k;
            }
            // The requirement at the centroid (the vertex mean; inside for any valid hex).
            const Key centroid{sum.x / 8, sum.y / 8, sum.z / 8};
            const int t = options.coverage(centroid);
            const int64_t size = base >> t;
            const double cube = std::pow(double(size) / double(base), 3);
            bool ok = v <= cube * (1 + 1e-9);
            for (int a = 0; a < 3; ++a) ok = ok && (hi[a] - lo[a]) * 4 <= size * 5;
            if (!ok) {
                if (acc.coverage++ < 3)
                    problem("hex " + std::to_string(h) + " at " + keyStr(centroid) +
                            " is coarser than its target level " + std::to_string(t));
            }
        }
    });
    for (const Acc& a : accs) {
        r.volume += a.volume;
        r.invertedHexes += a.inverted;
        r.coverageViolations += a.coverage;
    }
    const double h3 = std::pow(m.grid.cellSize, 3);
    r.volume *= h3;
    r.domainVolume = double(m.grid.dims[0]) * double(m.grid.dims[1]) * double(m.grid.dims[2]) * h3;
    return r;
}

std::string formatValidation(const ValidationReport& r) {
    std::ostringstream o;
    o << "hexes " << r.hexes << ", nodes " << r.nodes << "\n";
    o << "conformity: " << (r.conforming() ? "ok" : "FAILED") << " (open interior faces "
      << r.unmatchedInteriorFaces << ", over-shared " << r.overSharedFaces << ", misoriented "
      << r.misorientedFaces << ", duplicate nodes " << r.duplicateNodes << ", degenerate hexes "
      << r.degenerateHexes << ", unused nodes " << r.unusedNodes << ")\n";
    o << "jacobian: " << (r.invertedHexes == 0 ? "ok" : "FAILED") << " (inverted hexes "
      << r.invertedHexes << ")\n";
    o << "scaled jacobian: min " << r.quality.minSJ << ", mean " << r.quality.meanSJ << ", below 0.2: "
      << r.quality.below02 << ", below 0.4: " << r.quality.below04 << "\n";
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
