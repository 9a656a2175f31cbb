// validate.h: the checks a refined mesh must pass, as a library.
//
// - Conformity: every face is shared by exactly two hexes with opposite orientation,
//   except faces on the domain boundary; no face is shared by three or more; and no
//   boundary face has another boundary face's node or centre on its edge or inside it
//   (hanging nodes and T-junctions, found without knowing the domain).
// - Validity: positive Jacobian determinant at every corner of every hex (exact).
// - Quality: scaled Jacobian as Verdict defines it (corners and centre).
// - Cell fields: the level and template of each hex agree with its shape on the lattice,
//   and stored scaled Jacobians (a file's) with the recomputed ones.
// - Coverage: every hex whose centroid lies in a base cell with target level t is no
//   bigger than a level-t cube (volume), and reaches at most a quarter cell beyond one
//   (the 3-template's merge moves nodes by a quarter cell).
// - Volume: the hexes' exact trilinear volumes, summed in integer arithmetic on the node
//   keys, equal the domain's exactly.
// Runs in parallel over hexes; every figure and message is the same for any thread
// count. Memory is about 150 bytes per hex while it runs.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace hexrefine {

struct QualityStats {
    double minSJ = 1.0, meanSJ = 1.0, maxSJ = 1.0;
    // Bins of width 0.1 over [0,1]; bin 0 also holds values <= 0.
    std::array<int64_t, 10> histogram{};
    int64_t below02 = 0, below04 = 0, nonPositive = 0;
};

QualityStats qualityStats(const BigVector<float>& sj);

// The figures' sums, which merge exactly in any order, so that a rank's part can be
// reduced into the serial figures to the last bit: the mean's sum is in fixed point,
// each value rounded to a multiple of 2^-60 on its own (exact for every value >= 2^-36).
struct QualitySums {
    double minSJ = 2, maxSJ = -2;
    std::array<int64_t, 10> histogram{};
    int64_t below02 = 0, below04 = 0, nonPositive = 0, count = 0;
    __int128 sum = 0;  // of llround(v * 2^60)
    void add(const QualitySums& o);
    QualityStats stats() const;
};
QualitySums qualitySums(const BigVector<float>& sj);
// Its per-value terms: v in 2^-60 units, rounded (llround(ldexp(v, 60))), and the
// histogram's bin, clamp(floor(10 v), 0, 9).
int64_t fixedPoint60(float v);
int histogramBin(float v);

// Scaled Jacobian of every hex.
BigVector<float> scaledJacobians(const HexMesh& mesh);

// An exact sum of 128-bit integers: the high and low 64-bit halves summed apart, so
// 2^32 terms of up to 2^126 add up without overflow, in any order (and over ranks).
struct ExactSum {
    __int128 high = 0;
    unsigned __int128 low = 0;
    void add(__int128 v) {
        high += v >> 64;  // arithmetic shift: v = high * 2^64 + low
        low += uint64_t(v);
    }
    void add(const ExactSum& o) {
        high += o.high;
        low += o.low;
    }
    ExactSum normalised() const {
        ExactSum n;
        n.high = high + __int128(low >> 64);
        n.low = uint64_t(low);
        return n;
    }
    friend bool operator==(const ExactSum& a, const ExactSum& b) {
        const ExactSum x = a.normalised(), y = b.normalised();
        return x.high == y.high && x.low == y.low;
    }
    double toDouble() const {
        const ExactSum n = normalised();
        return std::ldexp(double(n.high), 64) + double(uint64_t(n.low));
    }
};

// The problems a report lists at most (the first few of each kind).
inline constexpr size_t kProblemsListed = 20;

struct ValidationReport {
    int64_t hexes = 0, nodes = 0;
    int64_t duplicateNodes = 0, unusedNodes = 0, degenerateHexes = 0;
    bool boxDomain = true;               // the mesh fills a known box (hexrefine's grid)
    int64_t boundaryFaces = 0;           // faces with one hex (on the box when boxDomain)
    int64_t unmatchedInteriorFaces = 0;  // hanging / open faces inside the domain
    int64_t overSharedFaces = 0;         // faces shared by more than two hexes
    int64_t misorientedFaces = 0;        // shared faces with the same orientation twice
    int64_t hangingFaces = 0;            // boundary faces another boundary face touches
    int64_t invertedHexes = 0;           // a corner Jacobian <= 0
    int64_t oversizedHexes = 0;          // too large for the lattice (> 2^37 units across)
    QualityStats quality;
    bool sjChecked = false, levelsChecked = false;
    int64_t sjMismatches = 0;     // stored scaled Jacobian differs from the recomputed one
    int64_t levelMismatches = 0;  // level or template disagrees with the hex's shape
    bool coverageChecked = false;
    int64_t coverageViolations = 0;
    double volume = 0, domainVolume = 0;
    bool volumeEqual = false;  // exactly (the sums of exact volumes)
    ExactSum volume12;         // 12 x the volume in units^3, exactly
    QualitySums qualitySums;   // what `quality` is made from, for reductions over ranks
    std::vector<std::string> problems;  // the first few of each kind, with locations

    bool conforming() const {
        return duplicateNodes == 0 && degenerateHexes == 0 && unmatchedInteriorFaces == 0 &&
               overSharedFaces == 0 && misorientedFaces == 0 && hangingFaces == 0;
    }
    bool volumeMatches() const { return volumeEqual; }
    bool ok() const {
        return conforming() && invertedHexes == 0 && oversizedHexes == 0 && coverageViolations == 0 &&
               sjMismatches == 0 && levelMismatches == 0 && (!boxDomain || volumeMatches());
    }
};

// Coverage requirement: the level the point (in mesh units) must be refined to.
using CoverageFn = std::function<int(const Key& point)>;

// From one level per base cell (index i + nx*(j + ny*k)).
CoverageFn coverageFromBaseLevels(const GridSpec& grid, int unitShift, const std::vector<uint8_t>& levels);
// From the cells each level must split: records (L, i, j, k) = level-L cell (i,j,k).
CoverageFn coverageFromSplitCells(int unitShift, const std::vector<std::array<int32_t, 4>>& cells);

struct ValidateOptions {
    CoverageFn coverage;                 // empty: coverage not checked
    const BigVector<float>* sj = nullptr;  // precomputed scaled Jacobians, else computed
    // The mesh must fill mesh.grid's box exactly (false for a foreign mesh: faces with
    // one hex are then counted, not judged, and the volume is reported only).
    bool boxDomain = true;
    // Scaled Jacobians stored with the mesh (a file's), compared with the recomputed ones.
    const BigVector<float>* storedSJ = nullptr;
    double sjTolerance = 1e-6;
    // mesh.level and mesh.origin describe the hexes on hexrefine's lattice (false for a
    // foreign mesh, whose keys are a quantised box).
    bool checkLevels = true;
    // Distance in units within which a node counts as on another face: 0 for exact
    // lattice keys, more for keys snapped from a foreign file's floating-point points.
    double tolerance = 0;
    // A rank's part (dist/validate_parts.h): its faces with one hex here whose partner is
    // on another rank (sorted (hex, face)), neither open nor on the boundary; and each
    // hex's id in the whole mesh, for the messages and their order.
    const std::vector<std::pair<uint32_t, uint8_t>>* acrossCut = nullptr;
    const BigVector<int64_t>* hexIds = nullptr;
};

ValidationReport validate(const HexMesh& mesh, const ValidateOptions& options);

// Shorthand with per-base-cell targets.
ValidationReport validateMesh(const HexMesh& mesh, const std::vector<uint8_t>* baseLevels = nullptr,
                              const BigVector<float>* sj = nullptr);

// volume, domainVolume and volumeEqual from volume12 and oversizedHexes.
void setVolumes(ValidationReport& r, const GridSpec& grid, int unitShift);

// Multi-line human-readable summary.
std::string formatValidation(const ValidationReport& r);

}  // namespace hexrefine
