// patterns.h: what one cell of a level holds, and how one pass changes it.
//
// Once a pass's marks are final, what happens inside a cell depends only on the marks
// on its own nodes and on which in-plane neighbours are 3-templates. So a cell's
// sub-hexes are kept as a *pattern* in the cell's own frame (keys relative to its min
// corner, a cell being kCellUnits wide), patterns are interned once, and a pass maps
// (pattern, marks, merges) to a new pattern through a cache. The same transition serves
// every cell with the same neighbourhood, on every thread and every rank: no global
// mutable mesh, no locks around geometry, and identical results whatever the split.
//
// Each sub-hex face records which cell lies across it (an offset in {-1,0,1}^3, or
// "interior" for a face shared inside the cell). That is what makes the refinement
// sheets topological: in pass d a face belongs to the sheet iff the cell across it is
// in the partner layer, even after a 3-template merge has turned it diagonal.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "core/key.h"
#include "core/refine_options.h"
#include "core/templates.h"
#include "core/units.h"

namespace hexrefine {

inline constexpr int64_t kCellUnits = int64_t(1) << kSubBits;
inline constexpr uint8_t kInteriorFace = 13;  // offset code of (0,0,0)

constexpr uint8_t offsetCode(int dx, int dy, int dz) {
    return uint8_t((dx + 1) + 3 * (dy + 1) + 9 * (dz + 1));
}
inline int offsetComponent(uint8_t code, int axis) {
    const int c[3] = {code % 3 - 1, (code / 3) % 3 - 1, code / 9 - 1};
    return c[axis];
}

// A set of a pattern's nodes, one bit each.
class PatternNodeBits {
public:
    PatternNodeBits() = default;
    explicit PatternNodeBits(size_t n) : w_((n + 63) / 64, 0) {}
    void set(size_t i) { w_[i >> 6] |= uint64_t(1) << (i & 63); }
    bool test(size_t i) const { return w_[i >> 6] >> (i & 63) & 1; }
    PatternNodeBits& operator|=(const PatternNodeBits& o) {
        for (size_t i = 0; i < w_.size() && i < o.w_.size(); ++i) w_[i] |= o.w_[i];
        return *this;
    }
    bool any() const {
        for (uint64_t v : w_)
            if (v) return true;
        return false;
    }
    const std::vector<uint64_t>& words() const { return w_; }
    friend bool operator==(const PatternNodeBits& a, const PatternNodeBits& b) { return a.w_ == b.w_; }

private:
    std::vector<uint64_t> w_;
};

struct Pattern {
    std::vector<Key> nodes;  // local keys
    std::vector<std::array<uint16_t, 8>> hexes;
    std::vector<uint8_t> tags;  // per hex: faces carrying a propagation tag
    std::vector<HexOrigin> origin;
    std::vector<std::array<uint8_t, 6>> neighbour;  // per hex face: offset code across it

    // Derived once when the pattern is interned.
    bool isCube = false;
    bool reachesOut = false;  // a node outside the cell's box (a 3-template merge's wedge)
    std::vector<float> sj;                 // scaled Jacobian per hex
    std::array<PatternNodeBits, 6> sheet;       // [2*pass + (side>0)]: nodes of sheet faces
    std::array<PatternNodeBits, 6> propagated;  // nodes this cell's tags propagate to
    std::array<std::vector<Key>, 6> propagatedOnBoundary;  // those shared with neighbours
    // Nodes the cell owns (those in its half-open box; on the axes flagged in the index,
    // the upper domain boundary too), and each node's index among them or -1.
    std::array<std::vector<uint16_t>, 8> claimed;
    std::array<std::vector<int32_t>, 8> claimedIndex;
    std::vector<std::pair<Key, uint16_t>> byKey;  // sorted, for lookups by position

    int findNode(const Key& k) const;
};

// A 3-template next to this cell: across `face`, with its unmarked corner U at the
// upper end (uHigh) or lower end of the shared plane edge's free axis.
struct MergeDesc {
    uint8_t face = 0;
    uint8_t uHigh = 0;
    friend bool operator==(const MergeDesc& a, const MergeDesc& b) {
        return a.face == b.face && a.uHigh == b.uHigh;
    }
};

struct TransitionInput {
    uint32_t pattern = 0;
    uint8_t pass = 0;  // 0,1,2 = X,Y,Z
    int8_t side = 1;   // +1: sheet plane at the cell's upper face along the pass axis
    uint8_t nMerges = 0;
    std::array<MergeDesc, 4> merges{};
    PatternNodeBits marks;  // marked nodes of the pattern
};

uint64_t transitionHash(const TransitionInput& in);
bool sameTransition(const TransitionInput& a, const TransitionInput& b);

class PatternTable {
public:
    explicit PatternTable(const RefineOptions& options);
    ~PatternTable();

    uint32_t cube(bool base) const { return base ? cubeBase_ : cubeUniform_; }
    const Pattern& operator[](uint32_t id) const;
    size_t size() const;

    // The pattern after one pass; cached, thread-safe.
    uint32_t apply(const TransitionInput& in);
    int64_t cacheHits() const { return hits_.load(); }
    int64_t cacheMisses() const { return misses_.load(); }

private:
    struct Impl;
    uint32_t intern(Pattern&& p);
    Pattern compute(const Pattern& p, const TransitionInput& in) const;

    RefineOptions opt_;
    std::unique_ptr<Impl> impl_;
    uint32_t cubeBase_ = 0, cubeUniform_ = 0;
    std::atomic<int64_t> hits_{0}, misses_{0};
};

// A thread's own front to the table's transition cache: the same few transitions
// repeat all over a level, so most lookups take no lock at all.
class LocalTransitions {
public:
    explicit LocalTransitions(PatternTable& table) : table_(table) {}
    uint32_t apply(const TransitionInput& in);

private:
    PatternTable& table_;
    std::unordered_map<uint64_t, std::vector<std::pair<TransitionInput, uint32_t>>> map_;
};

}  // namespace hexrefine
