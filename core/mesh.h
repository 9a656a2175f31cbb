// mesh.h: the hex mesh hexrefine produces, with exact integer node keys.
//
// Node keys are in "units": a base cell is 2^unitShift units wide, so every node the
// algorithm creates (midpoints and means of dyadic points) has integer coordinates.
// Physical position = origin + key * cellSize / 2^unitShift.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/big_vector.h"
#include "core/key.h"
#include "core/templates.h"

namespace hexrefine {

struct GridSpec {
    std::array<int64_t, 3> dims{0, 0, 0};  // base cells per axis
    double cellSize = 1.0;
    std::array<double, 3> origin{0.0, 0.0, 0.0};
    int64_t cellCount() const { return dims[0] * dims[1] * dims[2]; }
    // For estimates: dims can be large enough that the product overflows int64.
    double cellCountDouble() const { return double(dims[0]) * double(dims[1]) * double(dims[2]); }
};

struct HexMesh {
    GridSpec grid;
    int unitShift = 0;                         // base cell = 2^unitShift units
    BigVector<Key> nodes;                      // exact node keys
    BigVector<std::array<uint32_t, 8>> hexes;  // VTK_HEXAHEDRON order
    BigVector<uint8_t> level;                  // per hex
    BigVector<HexOrigin> origin;               // per hex: the template that made it

    size_t hexCount() const { return hexes.size(); }
    std::array<double, 3> position(uint32_t n) const { return positionOf(nodes[n]); }
    std::array<double, 3> positionOf(const Key& k) const {
        const double s = grid.cellSize / double(int64_t(1) << unitShift);
        return {grid.origin[0] + double(k.x) * s, grid.origin[1] + double(k.y) * s,
                grid.origin[2] + double(k.z) * s};
    }
};

}  // namespace hexrefine
