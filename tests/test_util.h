// Shared helpers for the tests: target-level grids built from boxes and cell lists.
#pragma once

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

}  // namespace hexrefine::testing
