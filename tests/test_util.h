// Shared helpers for the tests: target-level grids built from boxes and cell lists.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <initializer_list>
#include <vector>

#include "core/mesh.h"

namespace hexrefine::testing {

struct Targets {
    GridSpec grid;
    std::vector<uint8_t> level;  // i + nx*(j + ny*k)

    explicit Targets(int64_t nx, int64_t ny, int64_t nz) {
        grid.dims = {nx, ny, nz};
        level.assign(size_t(nx * ny * nz), 0);
    }
    uint8_t& at(int64_t i, int64_t j, int64_t k) {
        return level[size_t(i + grid.dims[0] * (j + grid.dims[1] * k))];
    }
    // Cells lo <= c < hi get at least level L.
    Targets& box(std::array<int64_t, 3> lo, std::array<int64_t, 3> hi, int L) {
        for (int64_t k = lo[2]; k < hi[2]; ++k)
            for (int64_t j = lo[1]; j < hi[1]; ++j)
                for (int64_t i = lo[0]; i < hi[0]; ++i)
                    if (at(i, j, k) < L) at(i, j, k) = uint8_t(L);
        return *this;
    }
    Targets& cells(std::initializer_list<std::array<int64_t, 3>> cs, int L) {
        for (const auto& c : cs) box(c, {c[0] + 1, c[1] + 1, c[2] + 1}, L);
        return *this;
    }
};

// A mesh as the sorted list of its hexes, each its 8 vertex keys in order plus level
// and origin: equal lists mean the same mesh, whatever the numbering.
inline std::vector<std::vector<int64_t>> canonical(const HexMesh& m) {
    std::vector<std::vector<int64_t>> out;
    out.reserve(m.hexes.size());
    for (size_t h = 0; h < m.hexes.size(); ++h) {
        std::vector<int64_t> v;
        v.reserve(26);
        for (uint32_t n : m.hexes[h]) v.insert(v.end(), {m.nodes[n].x, m.nodes[n].y, m.nodes[n].z});
        v.push_back(m.level[h]);
        v.push_back(int64_t(m.origin[h]));
        out.push_back(std::move(v));
    }
    std::sort(out.begin(), out.end());
    return out;
}

}  // namespace hexrefine::testing
