#include "core/cell_quality.h"

#include <algorithm>

#include "core/errors.h"

namespace hexrefine {

std::vector<std::pair<int64_t, float>> lowQualityCells(const HexMesh& mesh, const BigVector<float>& sj,
                                                       const std::array<int64_t, 3>& dims, const CellBox& owned) {
    std::vector<std::pair<int64_t, float>> out;
    if (owned.empty()) return out;
    // A transition hex can reach a little past its cell (at most a quarter of a base
    // cell), so its centroid may lie in the next cell, across the rank's border.
    const CellBox box = grown(owned, 1, dims);
    const int64_t bx = box.hi[0] - box.lo[0], by = box.hi[1] - box.lo[1];
    std::vector<float> low(size_t(box.cells()), 1.0f);
    const int64_t base = int64_t(8) << mesh.unitShift;  // the centroid is the sum of 8 corners
    for (size_t h = 0; h < mesh.hexes.size(); ++h) {
        Key s{0, 0, 0};
        for (uint32_t n : mesh.hexes[h]) s = s + mesh.nodes[n];
        std::array<int64_t, 3> c{};
        for (int a = 0; a < 3; ++a) c[size_t(a)] = std::clamp<int64_t>(s[a] / base, 0, dims[size_t(a)] - 1);
        if (!box.contains(c)) throw InternalError("cell quality: a hex's centroid lies more than a cell off its rank's box");
        float& m = low[size_t((c[0] - box.lo[0]) + bx * ((c[1] - box.lo[1]) + by * (c[2] - box.lo[2])))];
        m = std::min(m, sj[h]);
    }
    for (int64_t z = box.lo[2]; z < box.hi[2]; ++z)
        for (int64_t y = box.lo[1]; y < box.hi[1]; ++y)
            for (int64_t x = box.lo[0]; x < box.hi[0]; ++x) {
                const float m = low[size_t((x - box.lo[0]) + bx * ((y - box.lo[1]) + by * (z - box.lo[2])))];
                if (m < 1.0f) out.push_back({x + dims[0] * (y + dims[1] * z), m});
            }
    return out;
}

}  // namespace hexrefine
