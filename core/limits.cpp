#include "core/limits.h"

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

void checkFeasible(const GridSpec& grid, int levels, const SizeEstimate& e, double limit) {
    const double avail = limit > 0 ? limit : double(availableMemoryBytes());
    if (e.bytes > avail) {
        std::ostringstream o;
        o << "the mesh would have at least " << e.hexes << " hexes and need about " << humanBytes(e.bytes)
          << " of memory, but " << humanBytes(avail) << " is available; use a coarser grid, fewer levels or a "
          << "smaller refined region";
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
}

}  // namespace hexrefine
