#include "core/slice.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>

#include "core/errors.h"
#include "core/hex_topology.h"
#include "core/parallel_arrays.h"

namespace hexrefine {

SliceImage sliceFrame(const GridSpec& grid, int unitShift, const SliceSpec& spec, int finest) {
    SliceImage img;
    // Image axes: the other two in increasing order (x right, then y or z up).
    const int a = spec.axis, ua = a == 0 ? 1 : 0, va = a == 2 ? 1 : 2;
    img.axis = a;
    img.value = spec.value;
    const double unit = grid.cellSize / double(int64_t(1) << unitShift);
    const double plane = (spec.value - grid.origin[size_t(a)]) / unit;
    const double extentA = double(grid.dims[size_t(a)] << unitShift);
    if (plane < 0 || plane > extentA)
        throw InputError("--slice: the plane " + std::string(1, "xyz"[a]) + "=" + std::to_string(spec.value) +
                         " does not cut the grid");
    const double lenU = double(grid.dims[size_t(ua)]) * grid.cellSize;
    const double lenV = double(grid.dims[size_t(va)]) * grid.cellSize;
    // Pixel: an eighth of the finest cell, but no more than maxPixels along a side.
    img.pixel = std::max(grid.cellSize / double(int64_t(8) << finest), std::max(lenU, lenV) / spec.maxPixels);
    img.width = std::max(1, int(std::ceil(lenU / img.pixel - 1e-9)));
    img.height = std::max(1, int(std::ceil(lenV / img.pixel - 1e-9)));
    img.u0 = grid.origin[size_t(ua)];
    img.v0 = grid.origin[size_t(va)];
    return img;
}

int finestLevel(const HexMesh& m) {
    int finest = 0;
    for (uint8_t L : m.level) finest = std::max(finest, int(L));
    return finest;
}

SliceImage sliceMesh(const HexMesh& m, const BigVector<float>& sj, const SliceSpec& spec) {
    SliceImage img = sliceFrame(m.grid, m.unitShift, spec, finestLevel(m));
    drawSlice(img, m, sj, nullptr);
    return img;
}

void drawSlice(SliceImage& img, const HexMesh& m, const BigVector<float>& sj, const BigVector<int64_t>* ids) {
    if (ids && (ids->size() != m.hexes.size() || !std::is_sorted(ids->begin(), ids->end())))
        throw InternalError("slice: the hexes' ids are not one per hex, ascending");
    const int a = img.axis, ua = a == 0 ? 1 : 0, va = a == 2 ? 1 : 2;
    const double unit = m.grid.cellSize / double(int64_t(1) << m.unitShift);
    // The plane in units, nudged off the integer lattice so it never holds a node.
    const double p = std::floor((img.value - m.grid.origin[size_t(a)]) / unit) + 0.5;
    const size_t np = size_t(img.width) * size_t(img.height);
    // The lowest index wins, which is the lowest id (ids ascend with the index).
    AtomicArray<int64_t> owner = atomicsFilled<int64_t>(np, INT64_MAX);
    AtomicArray<uint8_t> border = atomicsFilled<uint8_t>(np, 0);
    const double pxUnits = img.pixel / unit;
    tbb::parallel_for(size_t(0), m.hexes.size(), [&](size_t h) {
        const auto& c = m.hexes[h];
        double lo = 1e300, hi = -1e300;
        for (uint32_t n : c) {
            lo = std::min(lo, double(m.nodes[n][a]));
            hi = std::max(hi, double(m.nodes[n][a]));
        }
        if (!(lo < p && p < hi)) return;
        // Cut points on the edges, in pixel coordinates.
        double pu[12], pv[12];
        int k = 0;
        for (const auto& e : kEdge) {
            const Key& A = m.nodes[c[size_t(e[0])]];
            const Key& B = m.nodes[c[size_t(e[1])]];
            const double da = double(A[a]) - p, db = double(B[a]) - p;
            if ((da < 0) == (db < 0)) continue;
            const double t = da / (da - db);
            pu[k] = (double(A[ua]) + t * double(B[ua] - A[ua])) / pxUnits;
            pv[k] = (double(A[va]) + t * double(B[va] - A[va])) / pxUnits;
            ++k;
        }
        if (k < 3) return;
        // Order around the centroid: the cut of a convex cell is convex.
        double cu = 0, cv = 0;
        for (int i = 0; i < k; ++i) cu += pu[i], cv += pv[i];
        cu /= k;
        cv /= k;
        int order[12];
        for (int i = 0; i < k; ++i) order[i] = i;
        std::sort(order, order + k, [&](int x, int y) {
            return std::atan2(pv[x] - cv, pu[x] - cu) < std::atan2(pv[y] - cv, pu[y] - cu);
        });
        double U[12], V[12];
        for (int i = 0; i < k; ++i) U[i] = pu[order[i]], V[i] = pv[order[i]];
        double umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
        for (int i = 0; i < k; ++i) {
            umin = std::min(umin, U[i]), umax = std::max(umax, U[i]);
            vmin = std::min(vmin, V[i]), vmax = std::max(vmax, V[i]);
        }
        const int x0 = std::max(0, int(std::floor(umin - 0.5))), x1 = std::min(img.width - 1, int(std::ceil(umax)));
        const int y0 = std::max(0, int(std::floor(vmin - 0.5))), y1 = std::min(img.height - 1, int(std::ceil(vmax)));
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                const double qu = x + 0.5, qv = y + 0.5;
                bool inside = true;
                double nearest = 1e300;
                for (int i = 0; i < k && inside; ++i) {
                    const int j = (i + 1) % k;
                    const double eu = U[j] - U[i], ev = V[j] - V[i];
                    const double cross = eu * (qv - V[i]) - ev * (qu - U[i]);
                    const double len = std::sqrt(eu * eu + ev * ev);
                    if (cross < 0) inside = false;
                    else if (len > 0) nearest = std::min(nearest, cross / len);
                }
                if (!inside) continue;
                const size_t idx = size_t(y) * size_t(img.width) + size_t(x);
                int64_t cur = owner[idx].load(std::memory_order_relaxed);
                while (int64_t(h) < cur && !owner[idx].compare_exchange_weak(cur, int64_t(h))) {
                }
                if (nearest < 0.75) border[idx].store(1, std::memory_order_relaxed);
            }
    });
    img.clearPixels();
    tbb::parallel_for(size_t(0), np, [&](size_t i) {
        const int64_t o = owner[i].load(std::memory_order_relaxed);
        img.border[i] = border[i].load(std::memory_order_relaxed);
        if (o == INT64_MAX) return;
        img.hex[i] = ids ? (*ids)[size_t(o)] : o;
        img.level[i] = m.level[size_t(o)];
        img.tmpl[i] = uint8_t(m.origin[size_t(o)]);
        img.quality[i] = sj[size_t(o)];
    });
}

}  // namespace hexrefine
