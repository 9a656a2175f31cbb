// job_stages.cpp: what the stages share (messages' number format, the grid's box, the
// size estimate from targets).
#include "io/job_stages.h"

#include <sstream>

namespace hexrefine::io::stage {

std::string fmt(double v) {
    std::ostringstream o;
    o.precision(6);
    o << v;
    return o.str();
}

std::string fmt3(const std::array<double, 3>& v) { return "(" + fmt(v[0]) + ", " + fmt(v[1]) + ", " + fmt(v[2]) + ")"; }

WorldBox gridBox(const GridSpec& g) {
    WorldBox b;
    b.addPoint(g.origin);
    b.addPoint({g.origin[0] + double(g.dims[0]) * g.cellSize, g.origin[1] + double(g.dims[1]) * g.cellSize,
                g.origin[2] + double(g.dims[2]) * g.cellSize});
    return b;
}

SizeEstimate estimateFromTargets(const GridSpec& g, const RefinementTargets& t) {
    SizeEstimate e;
    e.hexes = g.cellCountDouble();
    for (const auto& s : t.split) e.hexes += double(kHexesPerTargetSplit) * double(s->activeVoxelCount());
    e.bytes = e.hexes * kPeakBytesPerHex;
    return e;
}

}  // namespace hexrefine::io::stage
