// key.h: exact integer node keys.
//
// Every node hexrefine creates is a dyadic rational of the base lattice (midpoints and
// means of dyadic points), so a node is identified by its exact coordinates on a fine
// integer lattice: no floating-point tolerance anywhere. 64-bit components leave room
// for 2^20 sub-steps per cell at any level on grids far beyond what fits in memory.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <type_traits>

#include "core/big_vector.h"

namespace hexrefine {

struct Key {
    int64_t x = 0, y = 0, z = 0;
    int64_t operator[](int a) const { return a == 0 ? x : (a == 1 ? y : z); }
    int64_t& operator[](int a) { return a == 0 ? x : (a == 1 ? y : z); }
    friend bool operator==(const Key& a, const Key& b) {
        return a.x == b.x && a.y == b.y && a.z == b.z;
    }
    friend bool operator!=(const Key& a, const Key& b) { return !(a == b); }
    friend bool operator<(const Key& a, const Key& b) {
        if (a.z != b.z) return a.z < b.z;
        if (a.y != b.y) return a.y < b.y;
        return a.x < b.x;
    }
    friend Key operator+(const Key& a, const Key& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
    friend Key operator-(const Key& a, const Key& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
};

// The mesh's node array is sized, then written in full in parallel (core/big_vector.h).
template <>
struct LeaveUnset<Key> : std::true_type {
    static_assert(std::is_trivially_copyable_v<Key> && std::is_trivially_destructible_v<Key>);
};

struct KeyHash {
    size_t operator()(const Key& k) const noexcept {
        uint64_t h = uint64_t(k.x) * 0x9E3779B97F4A7C15ull;
        h ^= uint64_t(k.y) * 0xC2B2AE3D27D4EB4Full + (h << 6) + (h >> 2);
        h ^= uint64_t(k.z) * 0x165667B19E3779F9ull + (h << 6) + (h >> 2);
        return size_t(h ^ (h >> 29));
    }
};

}  // namespace hexrefine
