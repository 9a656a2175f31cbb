// Random target-level sets for property tests: fixed seeds, small grids, shapes that
// exercise concave edges and corners, holes, domain faces and both layer parities.
#pragma once

#include <random>

#include "tests/test_util.h"

namespace hexrefine::testing {

inline Targets randomTargets(uint64_t seed, int levels) {
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + uint64_t(levels));
    auto uni = [&](int lo, int hi) { return int(std::uniform_int_distribution<int>(lo, hi)(rng)); };
    const int lo = levels == 1 ? 3 : 5, hi = levels == 1 ? 10 : (levels == 2 ? 10 : 8);
    Targets t(uni(lo, hi), uni(lo, hi), uni(lo, hi));
    const int64_t nx = t.grid.dims[0], ny = t.grid.dims[1], nz = t.grid.dims[2];
    auto level = [&] { return uni(1, levels); };
    switch (seed % 4) {
        case 0: {  // scattered cells
            const int n = uni(1, 6);
            for (int i = 0; i < n; ++i) t.cells({{uni(0, int(nx) - 1), uni(0, int(ny) - 1), uni(0, int(nz) - 1)}}, level());
            break;
        }
        case 1: {  // union of boxes (L shapes, crosses, slabs), touching faces at random
            const int n = uni(1, 3);
            for (int i = 0; i < n; ++i) {
                std::array<int64_t, 3> a, b;
                for (int k = 0; k < 3; ++k) {
                    const int64_t m = t.grid.dims[size_t(k)];
                    a[size_t(k)] = uni(0, int(m) - 1);
                    b[size_t(k)] = std::min<int64_t>(m, a[size_t(k)] + uni(1, 4));
                }
                t.box(a, b, level());
            }
            break;
        }
        case 2: {  // a random blob grown from one cell
            std::array<int64_t, 3> c = {uni(0, int(nx) - 1), uni(0, int(ny) - 1), uni(0, int(nz) - 1)};
            const int steps = uni(2, 14);
            const int L = level();
            for (int i = 0; i < steps; ++i) {
                t.cells({{c[0], c[1], c[2]}}, (i % 3 == 0) ? level() : L);
                const int axis = uni(0, 2);
                c[size_t(axis)] = std::clamp<int64_t>(c[size_t(axis)] + (uni(0, 1) ? 1 : -1), 0,
                                                      t.grid.dims[size_t(axis)] - 1);
            }
            break;
        }
        default: {  // a noisy ball, possibly hollow (a ring or shell has a hole)
            const double cx = uni(0, int(nx)), cy = uni(0, int(ny)), cz = uni(0, int(nz));
            const double r = uni(1, 3) + 0.5;
            const bool hollow = uni(0, 1);
            for (int64_t k = 0; k < nz; ++k)
                for (int64_t j = 0; j < ny; ++j)
                    for (int64_t i = 0; i < nx; ++i) {
                        const double d = std::sqrt((i + .5 - cx) * (i + .5 - cx) + (j + .5 - cy) * (j + .5 - cy) +
                                                   (k + .5 - cz) * (k + .5 - cz));
                        const bool in = hollow ? (d < r && d > r - 1.2) : d < r;
                        if (in && uni(0, 9) > 0) t.cells({{i, j, k}}, levels == 1 ? 1 : uni(1, levels));
                    }
            break;
        }
    }
    return t;
}

}  // namespace hexrefine::testing
