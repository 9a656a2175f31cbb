#include "core/limits.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/errors.h"

namespace hexrefine {

SizeEstimate estimateSize(const GridSpec& grid, const std::vector<int64_t>& cellsPerLevel) {
    SizeEstimate e;
    e.hexes = double(grid.dims[0]) * double(grid.dims[1]) * double(grid.dims[2]);
    for (size_t L = 1; L < cellsPerLevel.size(); ++L)
        e.hexes += double(cellsPerLevel[L]) * (std::pow(8.0, double(L)) - 1.0);
    e.bytes = e.hexes * kPeakBytesPerHex;
    return e;
}

SizeEstimate estimateSurfaceRefinement(const GridSpec& grid, int levels, double area) {
    SizeEstimate e;
    const double finest = grid.cellSize / std::pow(2.0, levels);
    const double k = levels > 0 ? 20.0 * (1.0 - 0.45 * std::pow(0.5, double(levels - 1))) : 0.0;
    e.hexes = grid.cellCountDouble() + k * area / (finest * finest);
    e.bytes = e.hexes * kPeakBytesPerHex;
    e.lowerBound = false;
    return e;
}

SizeEstimate estimateFromSplitCells(const GridSpec& grid, const std::vector<double>& split) {
    SizeEstimate e;
    e.hexes = grid.cellCountDouble();
    for (double n : split) e.hexes += kHexesPerSplitCell * n;
    e.bytes = e.hexes * kPeakBytesPerHex;
    e.lowerBound = false;
    return e;
}

int64_t availableMemoryBytes() {
    std::ifstream f("/proc/meminfo");
    std::string key;
    int64_t value;
    std::string unit;
    while (f >> key >> value >> unit)
        if (key == "MemAvailable:") return value * 1024;
    return int64_t(8) << 30;
}

std::string humanBytes(double b) {
    const char* units[] = {"B", "KB", "MB", "GB", "TB", "PB", "EB"};
    int u = 0;
    while (b >= 1000 && u < 6) {
        b /= 1000;
        ++u;
    }
    char buf[64];
    if (b >= 1000) std::snprintf(buf, sizeof buf, "%.3g %s", b, units[u]);
    else std::snprintf(buf, sizeof buf, "%.3g %s", b, units[u]);
    return buf;
}

std::string humanCount(double n) {
    char buf[64];
    if (n < 1e6) std::snprintf(buf, sizeof buf, "%.0f", n);
    else if (n < 1e9) std::snprintf(buf, sizeof buf, "%.3g million", n / 1e6);
    else if (n < 1e12) std::snprintf(buf, sizeof buf, "%.3g billion", n / 1e9);
    else std::snprintf(buf, sizeof buf, "%.3g", n);
    return buf;
}

void checkFeasible(const GridSpec& grid, int levels, const SizeEstimate& e, double limit) {
    const double avail = limit > 0 ? limit : double(availableMemoryBytes());
    if (e.bytes > avail) {
        std::ostringstream o;
        if (!e.what.empty()) o << e.what << " would need about " << humanBytes(e.bytes);
        else
            o << "the mesh would have " << (e.lowerBound ? "at least " : "about ") << humanCount(e.hexes)
              << " hexes and need about " << humanBytes(e.bytes);
        o << " of memory, but " << humanBytes(avail) << " is available; use a coarser grid, fewer levels or a "
          << "smaller refined region";
        if (!e.lowerBound) o << " (or --max-memory BYTES to try anyway: this is an estimate)";
        throw InputError(o.str());
    }
    for (int a = 0; a < 3; ++a) {
        const double n = double(grid.dims[size_t(a)]) * std::pow(2.0, levels);
        if (n >= double(int64_t(1) << 30)) {
            std::ostringstream o;
            o << "the grid is too fine: " << grid.dims[size_t(a)] << " cells along " << "xyz"[a] << " at " << levels
              << " levels make " << n << " cells per axis, beyond the 2^30 the index space allows; "
              << "use fewer cells or levels";
            throw InputError(o.str());
        }
    }
    checkCoordinates(grid, levels);
}

void checkCoordinates(const GridSpec& grid, int levels) {
    const double finest = grid.cellSize / std::pow(2.0, levels);
    double far = 0, extent = 0;
    for (int a = 0; a < 3; ++a) {
        const double span = double(grid.dims[size_t(a)]) * grid.cellSize;
        extent = std::max(extent, span);
        far = std::max({far, std::abs(grid.origin[size_t(a)]), std::abs(grid.origin[size_t(a)] + span)});
    }
    std::ostringstream o;
    o.precision(6);
    // Volumes (h^3, the domain's) must stay finite and above the smallest doubles.
    if (!std::isfinite(far) || extent > 1e90 || finest < 1e-90) {
        o << "the grid spans " << extent << " with a finest cell of " << finest
          << ": volumes that large or small are beyond double precision; rescale the model (use other units)";
        throw InputError(o.str());
    }
    // Written coordinates are doubles: at distance `far` from 0 they are 2^-52 far apart.
    // Nodes sit down to a sixteenth of the finest cell apart; each must be placed to a
    // thousandth of the finest cell, or distinct nodes share coordinates when written.
    const double ulp = far * std::ldexp(1.0, -52);
    if (ulp > finest / 1024) {
        o << "coordinates cannot be told apart: at " << far << " from the origin of coordinates, doubles are " << ulp
          << " apart, more than a thousandth of the finest cell (" << finest << "); move the model nearer to 0 (for "
          << "example, subtract its centre from --origin and the input's coordinates) or use fewer levels";
        throw InputError(o.str());
    }
}

}  // namespace hexrefine
